// Write a file so that readers never see a half-written one: the bytes go to
// a temporary name beside the target and are renamed over it on success.
#pragma once
#include <cstddef>
#include <functional>
#include <ostream>
#include <string>
#include <vector>

namespace tulip {

// Calls `fill` with a stream in memory, then writes its bytes to
// "<path>.tmp-<pid>-<n>", fsyncs and renames it to `path`. Any exception (or
// a stream failure) leaves no temporary and propagates as DataError naming
// `path`.
void write_atomic(const std::string& path, const std::function<void(std::ostream&)>& fill);

// A piece of the bytes to write; the memory is the caller's.
struct ByteSpan {
  const void* data = nullptr;
  size_t size = 0;
};

// Same for pieces written one after another, straight from the caller's
// memory (one gather write, no copy into a stream or a joined buffer).
void write_atomic(const std::string& path, const std::vector<ByteSpan>& parts);

// Same for a whole byte buffer.
void write_atomic(const std::string& path, const std::string& bytes);

// Read a whole file; DataError naming the path when it cannot be read.
std::string read_file(const std::string& path);

}  // namespace tulip
