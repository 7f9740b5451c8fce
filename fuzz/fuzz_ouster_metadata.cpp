// Ouster sensor metadata JSON (the three layouts) and the profile made of it.
#include "fuzz/fuzz_common.h"
#include "lidar/formats/ouster.h"
#include "lidar/profile.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  tulip::fuzz::guarded([&] { tulip::parse_ouster_metadata(tulip::fuzz::bytes(data, size), "meta.json"); });
  const std::string path = tulip::fuzz::as_file(data, size, "meta.json");
  return tulip::fuzz::guarded([&] { tulip::load_profile(path); });
}
