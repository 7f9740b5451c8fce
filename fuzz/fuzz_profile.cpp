// Sensor profiles from JSON (custom profiles and sensor metadata files).
#include "fuzz/fuzz_common.h"
#include "lidar/profile.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = tulip::fuzz::as_file(data, size, "profile.json");
  return tulip::fuzz::guarded([&] { tulip::load_profile(path); });
}
