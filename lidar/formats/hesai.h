// Hesai Pandar64 point cloud UDP packets into frames (one revolution each),
// from the Pandar64 user manual (section 3.1, "Point Cloud Data Packet").
#pragma once
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "lidar/formats/spinning.h"
#include "lidar/point_cloud.h"

namespace tulip {

// "pandar64": the Hesai models read here.
bool is_hesai_model(const std::string& name);

// Per channel, channel 1 (the top beam) first, as the packet numbers them.
struct HesaiCalibration {
  std::vector<double> elevation_deg;
  std::vector<double> azimuth_offset_deg;  // added to the block's azimuth
};

// The manual's nominal angles (units are calibrated one by one: pass the
// unit's own angle-correction file for real data).
HesaiCalibration hesai_default_calibration();
// Hesai's angle-correction CSV: a `Channel,Elevation,Azimuth` header line
// (any names), then one `channel,elevation,azimuth` line per channel 1-64.
// DataError naming the file.
HesaiCalibration read_hesai_calibration(const std::string& path);

struct HesaiOptions {
  Echo echo = Echo::Strongest;
  HesaiCalibration calibration;  // empty: the manual's
  int image_cols = 0;            // range image width; 0: 1800 (0.2 deg, the 10 Hz resolution)
  bool image = true;             // false: clouds only
};

struct HesaiStats {
  size_t packets = 0;
  size_t packets_wrong_size = 0;    // neither 1194 nor 1198 bytes: skipped
  size_t packets_bad_header = 0;    // no 0xEEFF start, not 64 channels x 6 blocks, or no distance unit: skipped
  size_t packets_bad_mode = 0;      // return-mode byte not 0x37/0x38/0x39: skipped
  size_t blocks_bad = 0;            // azimuth >= 360 deg: skipped
  size_t frames_complete = 0;
  size_t frames_incomplete = 0;     // not a whole revolution: dropped
  size_t last_wrong_size = 0;       // for messages
};

struct HesaiTables {
  HesaiOptions opt;  // with the calibration filled in
  std::vector<int> ring_of;                // per channel: rank by elevation, 0 = lowest beam
  std::vector<double> cos_elev, sin_elev;  // per channel
  int cols = 0;
};

// One block of a revolution: where it lies in the frame's packet bytes, and
// its firing time (us, from the packet's timestamp).
struct HesaiBlock {
  size_t at = 0;
  double azimuth_cdeg = 0, t_us = 0;
  double distance_unit_m = 0.004;
};

// A complete revolution, its points not made yet (make_hesai_frame does it
// on any thread while the decoder reads on).
struct HesaiRevolution {
  uint64_t index = 0, capture_time_ns = 0;
  std::vector<uint8_t> packets;
  std::vector<HesaiBlock> blocks;
  std::shared_ptr<const HesaiTables> tables;
};

struct HesaiFrame {
  uint64_t index = 0;
  uint64_t capture_time_ns = 0;
  // Returns in firing order, x forward, y left, z up (the manual's x right /
  // y forward turned by 90 deg); ring = rank by elevation (0 = lowest beam);
  // time = seconds from the frame's first block.
  PointCloud cloud;
  // 64 x image_cols, row 0 = top beam, columns as a Velodyne frame's (rear
  // at column 0, forward at the centre, clockwise); the nearer return wins a
  // shared pixel. Intensity = reflectivity 0-255. Empty without an image.
  RangeImage image;
};

HesaiFrame make_hesai_frame(const HesaiRevolution& rev);

// Splits the packets into revolutions where the azimuth wraps past 0 (see
// TurnCoverage); incomplete ones are counted and dropped.
class HesaiDecoder {
 public:
  using Sink = std::function<void(HesaiRevolution&&)>;
  HesaiDecoder(HesaiOptions opt, Sink on_complete_frame);

  void add_packet(const uint8_t* data, size_t size, uint64_t capture_time_ns);
  void finish();
  const HesaiStats& stats() const { return stats_; }

  static constexpr size_t kPacketBytes = 1194, kPacketBytesWithSequence = 1198;

 private:
  bool packet_ok(const uint8_t* data, size_t size);
  bool advance(double azimuth_cdeg, uint64_t capture_time_ns);
  void end_frame();

  std::shared_ptr<const HesaiTables> tables_;
  Sink sink_;
  HesaiStats stats_;
  bool active_ = false;
  uint64_t next_index_ = 0;
  HesaiRevolution frame_;
  TurnCoverage turn_;
};

}  // namespace tulip
