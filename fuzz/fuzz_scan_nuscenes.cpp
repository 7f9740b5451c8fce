// nuScenes .pcd.bin files (float32 x y z intensity ring) through read_scan.
#include "fuzz/fuzz_common.h"
#include "lidar/scan_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = tulip::fuzz::as_file(data, size, "scan.pcd.bin");
  return tulip::fuzz::guarded([&] { tulip::read_scan(path); });
}
