// torch.save zip archives: the zip directory, records, CRCs and the pickle.
#include "fuzz/fuzz_common.h"
#include "serialize/archive.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return tulip::fuzz::guarded([&] { tulip::parse_torch_archive(tulip::fuzz::bytes(data, size), "fuzz.pth"); });
}
