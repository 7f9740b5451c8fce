// Velodyne VLP-16, VLP-32C, HDL-32E and HDL-64E 1206-byte data packets into
// frames (one revolution each), from the sensors' user manuals.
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

enum class VelodyneModel { Vlp16, Vlp32c, Hdl32e, Hdl64e };

// "vlp16", "vlp32c", "hdl32" (or "hdl32e"), "hdl64" (or "hdl64e"); UsageError otherwise.
VelodyneModel velodyne_model_from_name(const std::string& name);
const char* velodyne_model_name(VelodyneModel m);
int velodyne_lasers(VelodyneModel m);

// Per laser, numbered as in the packet (firing order, not elevation order).
struct VelodyneCalibration {
  std::vector<double> elevation_deg;
  std::vector<double> azimuth_offset_deg;  // subtracted from the firing azimuth (VeloView / ROS sign)
  std::vector<double> distance_offset_m;   // added to the measured distance
  double distance_unit_m = 0.002;
};

// The manuals' tables. HDL-64E units are calibrated one by one, so its
// default is only nominal (upper block +2 to -8.33 deg in 1/3 deg steps,
// lower -8.83 to -24.33 in 1/2 deg steps, no offsets): pass the unit's own
// table for real data.
VelodyneCalibration velodyne_default_calibration(VelodyneModel m);
// A table as JSON: {"elevation_deg": [...], "azimuth_offset_deg": [...],
// "distance_offset_m": [...], "distance_unit_m": 0.002}; only elevation_deg
// is required, every array has one entry per laser. DataError naming the file.
VelodyneCalibration read_velodyne_calibration(const std::string& path, VelodyneModel m);

struct VelodyneOptions {
  VelodyneModel model = VelodyneModel::Vlp16;
  Echo echo = Echo::Strongest;
  VelodyneCalibration calibration;  // empty elevation_deg: the model's default
  int image_cols = 0;               // range image width; 0: 1800 for VLP, 2048 for HDL
  bool image = true;                // false: clouds only (the image is a pass more per point)
};

struct VelodyneFrame {
  uint64_t index = 0;         // frames counted from the start of the capture (complete or not)
  uint64_t capture_time_ns = 0;  // capture time of the packet that began the frame
  // Points with a return in firing order, x forward, y left, z up (the
  // manual's x right / y forward turned by 90 deg); ring = laser rank by
  // elevation (0 = lowest beam); time = seconds from the frame's first firing.
  PointCloud cloud;
  // lasers x image_cols, row 0 = top beam, column = azimuth bin with the
  // rear at column 0 and forward at the centre, clockwise (as Ouster's);
  // the nearer return wins a shared pixel. Intensity = reflectivity 0-255.
  // Empty when VelodyneOptions::image is false.
  RangeImage image;
};

struct VelodyneStats {
  size_t packets = 0;
  size_t packets_wrong_size = 0;     // not 1206 bytes: skipped
  size_t packets_wrong_product = 0;  // factory byte names another model: skipped
  size_t packets_bad_mode = 0;       // return-mode byte not 0x37/0x38/0x39: skipped
  size_t blocks_bad = 0;             // block flag or azimuth out of range: skipped
  size_t frames_complete = 0;
  size_t frames_incomplete = 0;      // not a whole revolution (capture edges, lost packets): dropped
  int last_product = -1;             // the last unexpected product byte
};

// What turning firings into points needs, fixed for a decoder's life.
struct VelodyneTables {
  VelodyneOptions opt;  // with the calibration filled in
  std::vector<int> ring_of;                  // per laser
  std::vector<double> cos_elev, sin_elev;    // per laser, once: every point of a laser shares them
  int cols = 0;                              // image width
};

// One firing sequence of a frame: where its blocks lie in the frame's packet
// bytes and the azimuth and timing to give its points.
struct VelodyneFiring {
  size_t block[2] = {0, 0};  // byte offsets into VelodyneRevolution::packets
  int laser_base[2] = {0, 0};
  int count = 0;             // blocks: 2 on the HDL-64E (upper + lower), else 1
  int seq = 0;               // sequence within the block (VLP-16: 0 or 1)
  uint32_t packet_us = 0;    // the packet's timestamp
  double az = 0, rate = 0, t_us = 0;  // centidegrees, centidegrees per us, us from the packet time
};

// A complete revolution as the packets gave it, its points not made yet:
// it holds the packets' bytes and shares the decoder's tables, so
// make_velodyne_frame can run on any thread, several at once, while the
// decoder reads on.
struct VelodyneRevolution {
  uint64_t index = 0, capture_time_ns = 0;
  std::vector<uint8_t> packets;  // the packets that fired in it, whole
  std::vector<VelodyneFiring> firings;
  std::shared_ptr<const VelodyneTables> tables;
};

VelodyneFrame make_velodyne_frame(const VelodyneRevolution& rev);

// Splits the packet stream into revolutions where the azimuth wraps past 0.
// A frame is complete when its firings cover 0..360 deg with no gap wider
// than 4 nominal firing steps; incomplete frames are counted and dropped.
class VelodyneDecoder {
 public:
  using Sink = std::function<void(VelodyneRevolution&&)>;
  VelodyneDecoder(VelodyneOptions opt, Sink on_complete_frame);

  void add_packet(const uint8_t* data, size_t size, uint64_t capture_time_ns);
  void finish();
  const VelodyneStats& stats() const { return stats_; }

  static constexpr size_t kPacketBytes = 1206;

 private:
  struct Group;
  bool packet_ok(const uint8_t* data);
  void advance(double azimuth_cdeg, uint64_t capture_time_ns);
  void add_firing(const Group& g, int seq, const uint8_t* packet, uint32_t packet_us);
  void end_frame();

  std::shared_ptr<const VelodyneTables> tables_;
  Sink sink_;
  VelodyneStats stats_;
  // The frame being assembled.
  bool active_ = false;
  uint64_t next_index_ = 0;
  VelodyneRevolution frame_;
  size_t copied_ = 0;  // stats_.packets when frame_.packets last took a packet (0: none yet)
  TurnCoverage turn_;
  size_t last_firings_ = 0, last_bytes_ = 0;  // the last frame's, to reserve the next one's
};

}  // namespace tulip
