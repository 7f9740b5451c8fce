// Sensor captures: a pcap of an Ouster (+ its metadata JSON), a Velodyne or
// a Hesai (+ the model name), streamed frame by frame.
#pragma once
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>

#include "lidar/formats/hesai.h"
#include "lidar/formats/pcap.h"
#include "lidar/formats/velodyne.h"
#include "lidar/point_cloud.h"

namespace tulip {

struct CaptureOptions {
  std::string ouster_metadata;     // an Ouster capture: the sensor's metadata JSON
  std::string sensor;              // or a Velodyne (vlp16, vlp32c, hdl32, hdl64) or Hesai (pandar64) one
  std::string sensor_calibration;  // optional: a Velodyne per-laser table (JSON, see velodyne.h) or
                                   // a Hesai angle-correction CSV (hesai.h)
  Echo echo = Echo::Strongest;
  int image_cols = 0;              // Velodyne / Hesai range-image width (0: the model's default)
  bool image = true;               // Velodyne / Hesai: false = clouds only, CaptureFrame::image empty
  int udp_port = 0;                // 0: the metadata's lidar port (Ouster) or 2368 (Velodyne, Hesai)
};

struct CaptureFrame {
  uint64_t frame_id = 0;      // Ouster: the sensor's frame id; Velodyne, Hesai: revolution index in the capture
  uint64_t timestamp_ns = 0;  // Ouster: first column's sensor time; Velodyne, Hesai: capture time
  PointCloud cloud;           // returns only, with ring and time (conventions: ouster.h, velodyne.h, hesai.h)
  RangeImage image;           // row 0 = top beam, metres, intensity = reflectivity
};

struct CaptureStats {
  size_t frames_complete = 0;
  size_t frames_incomplete = 0;   // dropped
  size_t packets_used = 0;        // lidar packets of the right size and kind
  size_t packets_skipped = 0;     // on the lidar port but of the wrong size / type / product / mode
  size_t packets_other_port = 0;  // IMU, position and everything else
  size_t columns_invalid = 0;     // Ouster columns with a bad status or measurement id
  PcapStats pcap;
  bool stopped_early = false;     // on_frame asked to stop
};

// Calls on_frame with each complete frame in capture order, holding only
// the frame being assembled; on_frame returns false to stop reading. Bad
// requests (neither or both sensors given, unknown model) throw UsageError;
// an unreadable capture or metadata, or a capture with no packet that fits
// the sensor, throws DataError naming the file.
CaptureStats read_capture(const std::string& pcap_path, const CaptureOptions& opt,
                          const std::function<bool(CaptureFrame&)>& on_frame);

// A complete frame whose points are not made yet (most of decoding's work):
// make() gives its CaptureFrame on any thread, several at once, while the
// capture is read on; it holds what it needs (the frame's packet data and
// the decoder's tables).
struct PendingCaptureFrame {
  uint64_t frame_id = 0;
  std::function<CaptureFrame()> make;
};

// A capture read on demand: next() reads packets until the next complete
// frame and gives it (its points not made yet), or nothing after the last.
// Errors as read_capture's, each thrown by the next() that meets it: a
// damaged file after the frames before the damage; a capture with no packet
// that fits the sensor at its end. Bad requests throw UsageError here.
class CaptureReader {
 public:
  CaptureReader(const std::string& pcap_path, const CaptureOptions& opt);
  ~CaptureReader();
  CaptureReader(const CaptureReader&) = delete;
  CaptureReader& operator=(const CaptureReader&) = delete;

  std::optional<PendingCaptureFrame> next();
  // So far; complete once next() gave nothing.
  CaptureStats stats() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// read_capture handing each complete frame over before its points are made,
// for a caller that spreads that work over threads. Same frames, stats and
// errors.
CaptureStats read_capture_frames(const std::string& pcap_path, const CaptureOptions& opt,
                                 const std::function<bool(PendingCaptureFrame&&)>& on_frame);

// ".pcap" or ".pcapng" (any case).
bool is_capture_path(const std::string& path);

}  // namespace tulip
