// Scan and range-image files. Every reader validates each header field and
// throws DataError "<path>: <problem>"; every writer is atomic.
#pragma once
#include <string>

#include "lidar/point_cloud.h"
#include "lidar/profile.h"

namespace tulip {

enum class ScanFormat { Bin, Pcd, Ply, Npy, Rimg, Unknown };
ScanFormat format_from_extension(const std::string& path);

struct WriteOptions {
  bool binary = true;  // PCD/PLY: binary (default) or ascii
};

// Point clouds: .bin (KITTI float32 xyzi), .pcd (v0.7 ascii/binary), .ply
// (ascii/binary_little_endian), .npy (N x 3 or N x 4 float).
PointCloud read_scan(const std::string& path);
void write_scan(const std::string& path, const PointCloud& cloud, const WriteOptions& opt = {});

// True when `path` holds a range image rather than points (.rimg, or a .npy
// whose shape is H x W, H x W x 2 or B x C x H x W).
bool is_range_image_file(const std::string& path);

// Range images: .npy (H x W, H x W x 2 range+intensity, B x C x H x W: first
// image), .rimg (CARLA). `normalized`: values are range/max_range (as the
// network's files) and get multiplied by profile.max_range.
RangeImage read_range_image(const std::string& path, bool normalized = false, float max_range = 1.f);
// .npy: H x W x 2 float32 (range, intensity), the reference dataset layout;
// .rimg: CARLA's float16 layout (range only).
void write_range_image(const std::string& path, const RangeImage& image);

}  // namespace tulip
