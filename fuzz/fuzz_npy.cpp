// NumPy .npy arrays (v1-v3 headers, every dtype we accept), and the same
// bytes as a range image file.
#include "fuzz/fuzz_common.h"
#include "lidar/npy.h"
#include "lidar/scan_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  tulip::fuzz::guarded([&] { tulip::parse_npy(tulip::fuzz::bytes(data, size), "fuzz.npy"); });
  const std::string path = tulip::fuzz::as_file(data, size, "image.npy");
  return tulip::fuzz::guarded([&] { tulip::read_range_image(path); });
}
