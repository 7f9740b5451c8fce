// The sensors the capture harnesses decode for: a small Ouster (8 beams,
// 512 columns, the low-data profile; metadata in memory as the tests
// write it) and the four Velodyne models, with captures of each encoded by
// the test suite's packet builder.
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

}  // namespace tulip::fuzz
