// Ouster OS lidar packets (LEGACY and the RNG19 / RNG15 UDP profiles) into
// frames: a destaggered range image and a point cloud in the sensor frame,
// following Ouster's "Lidar Data Format" and "Coordinate Frames" docs.
#pragma once
#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "lidar/point_cloud.h"

namespace tulip {

enum class OusterProfile { Legacy, Single, Dual, LowData };

// "LEGACY", "RNG19_RFL8_SIG16_NIR16", "RNG19_RFL8_SIG16_NIR16_DUAL", "RNG15_RFL8_NIR8".
const char* ouster_profile_name(OusterProfile p);

struct OusterMetadata {
  std::string path;        // the metadata file, named in every error
  std::string lidar_mode;  // e.g. "1024x10"
  int udp_port_lidar = 7502;
  OusterProfile profile = OusterProfile::Legacy;
  int pixels_per_column = 0, columns_per_packet = 0, columns_per_frame = 0;
  int column_first = 0, column_last = 0;  // column_window, inclusive; first > last wraps past 0
  std::vector<int> pixel_shift_by_row;
  std::vector<double> altitude_deg, azimuth_deg;  // per beam, beam 0 = top
  double beam_origin_mm = 0;                      // lidar_origin_to_beam_origin_mm
  double beam_origin_z_mm = 0;                    // beam_to_lidar_transform z (newer sensors), else 0
  std::array<double, 16> lidar_to_sensor{};       // row-major 4x4, translation in mm
  // Fields the file lacked that were filled with Ouster's documented defaults
  // for that layout (only the old flat layout without `data_format`).
  std::vector<std::string> defaulted;
};

// Reads the metadata JSON of any firmware: the old flat layout (no
// `data_format`: LEGACY packets, gen-1 defaults), the flat layout with
// `data_format` (fw 2.0-2.3), and the nested layout (`beam_intrinsics`,
// `lidar_intrinsics`, `lidar_data_format`, `config_params`; fw 2.4+).
// Missing or bad fields throw DataError naming the file and the field.
OusterMetadata read_ouster_metadata(const std::string& path);
OusterMetadata parse_ouster_metadata(const std::string& json_text, const std::string& path);

// Bytes of one lidar packet under the metadata's profile and geometry.
size_t ouster_packet_bytes(const OusterMetadata& meta);

struct OusterFrame {
  uint16_t frame_id = 0;
  uint64_t timestamp_ns = 0;  // the earliest column timestamp of the frame
  // pixels_per_column x columns_per_frame, destaggered, metres, row 0 = beam 0
  // (the top beam), intensity = reflectivity in the sensor's units.
  RangeImage image;
  // Returns only (range > 0), row by row of the destaggered image; ring =
  // beam index (0 = top beam, Ouster's own numbering); time = seconds from
  // timestamp_ns; intensity = reflectivity.
  PointCloud cloud;
};

struct OusterStats {
  size_t packets = 0;               // packets given to the decoder
  size_t packets_wrong_size = 0;    // size does not match the profile: skipped
  size_t packets_wrong_type = 0;    // packet type is not lidar (1): skipped
  size_t columns_invalid = 0;       // status says not valid, or measurement id out of range / window
  size_t frames_complete = 0;
  size_t frames_incomplete = 0;     // some column of the window missing or invalid: dropped
  size_t last_wrong_size = 0;       // the size of the last skipped packet, for messages
};

// What turning a frame's pixels into points needs, fixed for a decoder's life.
struct OusterTables {
  OusterMetadata meta;
  // Per unit-range beam direction and beam-origin offset, (row, measurement id).
  std::vector<double> dir, offset;
};

// A complete frame as its packets gave it (staggered, row-major, measurement
// id as column), its points not made yet: make_ouster_frame can run on any
// thread, several at once, while the decoder reads on.
struct OusterScan {
  uint16_t frame_id = 0;
  std::vector<uint32_t> range_mm;
  std::vector<uint16_t> reflectivity;
  std::vector<uint64_t> column_time;
  std::vector<uint8_t> column_ok;
  std::shared_ptr<const OusterTables> tables;
};

OusterFrame make_ouster_frame(const OusterScan& scan);

// Assembles frames from lidar packets in arrival order. A frame ends when a
// packet (LEGACY: a column) of another frame id arrives, or at finish(); it
// is complete when every column of column_window arrived with valid status.
class OusterDecoder {
 public:
  using Sink = std::function<void(OusterScan&&)>;
  OusterDecoder(const OusterMetadata& meta, Sink on_complete_frame);

  void add_packet(const uint8_t* data, size_t size);
  void finish();
  const OusterStats& stats() const { return stats_; }
  const OusterMetadata& metadata() const { return tables_->meta; }

 private:
  void add_column(const uint8_t* col, uint16_t packet_frame_id);
  void start_frame(uint16_t frame_id);
  void end_frame();
  bool window_complete() const;

  std::shared_ptr<const OusterTables> tables_;
  const OusterMetadata& meta_;  // tables_->meta
  Sink sink_;
  OusterStats stats_;
  size_t packet_bytes_ = 0, column_bytes_ = 0, header_bytes_ = 0, pixel_bytes_ = 0;
  bool active_ = false;
  OusterScan frame_;  // the frame being assembled
};

// Destagger: pixel (row, measurement id c) goes to column (c + shift[row]) mod W.
int ouster_destaggered_column(int c, int shift, int width);

}  // namespace tulip
