// The sensors the capture harnesses decode for: a small Ouster (8 beams,
// 512 columns, the low-data profile; metadata in memory as the tests
// write it), the four Velodyne models and the Hesai Pandar64, with captures
// of each encoded by the test suite's packet builder.
#pragma once
#include <string>

#include "fuzz/fuzz_common.h"
#include "tests/lidar/capture_test_util.h"

namespace tulip::fuzz {

// The names `--sensor` takes, indexed by a model number 0-3 from the input.
inline constexpr const char* kVelodyneSensors[4] = {"vlp16", "vlp32c", "hdl32", "hdl64"};

inline const std::string& ouster_metadata_path() {
  static const std::string path = [] {
    const std::string json = testing::ouster_meta_json(testing::OusterSpec(), testing::MetaLayout::Flat);
    return as_file(reinterpret_cast<const uint8_t*>(json.data()), json.size(), "meta.json");
  }();
  return path;
}

// A whole turn at 1 degree a firing where it fits in the harnesses' 64 KiB
// (12 firings a packet); a few packets of the others (HDL-64E, dual return).
inline std::string velodyne_capture(int model, bool dual) {
  testing::VeloSpec v;
  v.model = velodyne_model_from_name(kVelodyneSensors[model]);
  if (dual) v.mode = 0x39;
  v.packets = 4;
  if (testing::velo_firings_per_packet(v) == 12) v.step = 100, v.start = 0, v.packets = 30;
  testing::PcapBuilder b;
  for (int p = 0; p < v.packets; ++p) b.datagram(testing::velodyne_packet(v, p), 2368, uint64_t(p) * 1000000);
  return b.bytes;
}

// A Pandar64 capture at 1 degree a round: a whole turn (60 packets, beyond
// the harnesses' 64 KiB: for a fixed capture file) or the 50 packets that fit.
inline std::string hesai_capture(bool dual, bool whole) {
  testing::HesaiSpec h;
  if (dual) h.mode = 0x39;
  h.step = 100, h.start = 0;
  h.packets = whole ? 36000 / h.step / testing::hesai_rounds_per_packet(h) : 50;
  testing::PcapBuilder b;
  for (int p = 0; p < h.packets; ++p) b.datagram(testing::hesai_packet(h, p), 2368, uint64_t(p) * 1000000);
  return b.bytes;
}

}  // namespace tulip::fuzz
