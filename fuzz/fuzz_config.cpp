// Run configs, JSON or YAML (the first byte picks which).
#include "fuzz/fuzz_common.h"
#include "util/config_file.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const std::string path = tulip::fuzz::as_file(data + 1, size - 1, data[0] & 1 ? "run.yaml" : "run.json");
  return tulip::fuzz::guarded([&] { tulip::read_config_file(path); });
}
