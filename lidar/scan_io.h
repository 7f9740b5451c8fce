// Scan and range-image files. Every reader validates each header field and
// throws DataError "<path>: <problem>"; every writer is atomic.
#pragma once
#include <string>

#include "lidar/point_cloud.h"
#include "util/atomic_file.h"  // Durability
#include "lidar/profile.h"

namespace tulip {

enum class ScanFormat { Bin, Pcd, Ply, Npy, Rimg, Unknown };
ScanFormat format_from_extension(const std::string& path);  // .pcd.bin is Bin

struct ReadOptions {
  std::string bin_fields{};  // .bin layout (see bin_layout); empty: by name. Other formats ignore it.
};

struct WriteOptions {
  bool binary = true;      // PCD/PLY: binary (default) or ascii
  bool compress = false;   // PCD: DATA binary_compressed (PCL's LZF); needs `binary`
  std::string bin_fields{};  // .bin layout (see bin_layout); empty: by name
  Durability durability = Durability::Now;  // Deferred only into a StagedFolder
};

// Point clouds: .bin (raw float32 records, see bin_layout), .pcd (v0.7
// ascii/binary/binary_compressed), .ply (ascii/binary_little_endian), .npy
// (N x 3 or N x 4 float). PCD and .bin fill PointCloud::ring and ::time when
// the file has them (time in seconds; PCD clock times such as epoch stamps
// become offsets from the scan's earliest point); PCD drops points with a
// NaN or infinite coordinate.
PointCloud read_scan(const std::string& path, const ReadOptions& opt = {});
// PCD writes x y z [intensity] [ring (uint16)] [time (float32 seconds)].
void write_scan(const std::string& path, const PointCloud& cloud, const WriteOptions& opt = {});

// The field letters a raw .bin file at `path` is read and written with, one
// float32 each: x y z, i = intensity, r = ring (whole numbers), t = time (s).
// `fields` when given (any order, x y z required; UsageError otherwise), else
// nuScenes "xyzir" for names ending in .pcd.bin and KITTI "xyzi" for the rest.
// Writing a layout with r or t needs a cloud that has rings / times.
std::string bin_layout(const std::string& path, const std::string& fields = "");
// The layout in words, e.g. "nuScenes x y z intensity ring (float32)".
std::string bin_layout_name(const std::string& layout);

// True when `path` holds a range image rather than points (.rimg, or a .npy
// whose shape is H x W, H x W x 2 or B x C x H x W).
bool is_range_image_file(const std::string& path);

// Range images: .npy (H x W, H x W x 2 range+intensity, B x C x H x W: first
// image), .rimg (CARLA). `normalized`: values are range/max_range (as the
// network's files) and get multiplied by profile.max_range.
RangeImage read_range_image(const std::string& path, bool normalized = false, float max_range = 1.f);
// .npy: H x W x 2 float32 (range, intensity), the reference dataset layout;
// .rimg: CARLA's float16 layout (range only).
void write_range_image(const std::string& path, const RangeImage& image, Durability durability = Durability::Now);

}  // namespace tulip
