// Shared by the harnesses: a reader may refuse any input with DataError or
// UsageError (that is its job); every other outcome — a crash, a sanitizer
// report, any other exception — is a finding.
#pragma once
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <fstream>
#include <string>

#include "util/error.h"

namespace tulip::fuzz {

template <class F>
int guarded(F&& f) {
  try {
    f();
  } catch (const DataError&) {
  } catch (const UsageError&) {
  }
  return 0;
}

inline std::string bytes(const uint8_t* data, size_t size) { return std::string(reinterpret_cast<const char*>(data), size); }

// Readers that take a path get the input as a file (in memory-backed /dev/shm
// when there is one); the name keeps the extension that selects the format.
inline std::string as_file(const uint8_t* data, size_t size, const std::string& name) {
  static const std::string dir = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
  const std::string path = dir + "/tulip-fuzz-" + std::to_string(getpid()) + "-" + name;
  std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(data), std::streamsize(size));
  return path;
}

}  // namespace tulip::fuzz
