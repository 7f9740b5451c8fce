// The sensors the capture harness decodes for: a small Ouster (8 beams,
// 512 columns, the low-data profile; metadata in memory as the tests
// write it) and the four Velodyne models. The first input byte picks one.
#pragma once
#include <string>

#include "fuzz/fuzz_common.h"
#include "tests/lidar/capture_test_util.h"

namespace tulip::fuzz {

// Indexed by bits 1-2 of the first byte when bit 0 is set.
inline constexpr const char* kVelodyneSensors[4] = {"vlp16", "vlp32c", "hdl32", "hdl64"};

inline const std::string& ouster_metadata_path() {
  static const std::string path = [] {
    const std::string json = testing::ouster_meta_json(testing::OusterSpec(), testing::MetaLayout::Flat);
    return as_file(reinterpret_cast<const uint8_t*>(json.data()), json.size(), "meta.json");
  }();
  return path;
}

}  // namespace tulip::fuzz
