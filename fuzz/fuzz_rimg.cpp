// CARLA .rimg range images (uint64 H, W, then float16 pixels).
#include "fuzz/fuzz_common.h"
#include "lidar/scan_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = tulip::fuzz::as_file(data, size, "image.rimg");
  return tulip::fuzz::guarded([&] { tulip::read_range_image(path); });
}
