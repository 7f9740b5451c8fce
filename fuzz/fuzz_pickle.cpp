// The checkpoint pickle reader, alone: storages load as zeros of the size
// the pickle asks for, up to a bound (the archive reader checks sizes
// against the file before this point).
#include "fuzz/fuzz_common.h"
#include "serialize/pickle.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  auto load = [](const std::string&, torch::ScalarType dtype, int64_t numel) {
    if (numel > (int64_t{1} << 20)) throw tulip::DataError("fuzz: storage too large");
    return torch::zeros({numel}, torch::TensorOptions().dtype(dtype));
  };
  return tulip::fuzz::guarded([&] { tulip::pickle::parse(tulip::fuzz::bytes(data, size), load, "fuzz.pkl"); });
}
