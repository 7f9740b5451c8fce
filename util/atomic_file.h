// Write a file so that readers never see a half-written one: the bytes go to
// a temporary name beside the target and are renamed over it on success.
#pragma once
#include <functional>
#include <ostream>
#include <string>

namespace tulip {

// Calls `fill` with a stream on "<path>.tmp-<pid>-<n>", flushes, fsyncs and
// renames it to `path`. Any exception (or a stream failure) removes the
// temporary and propagates as DataError naming `path`.
void write_atomic(const std::string& path, const std::function<void(std::ostream&)>& fill);

// Same for a whole byte buffer.
void write_atomic(const std::string& path, const std::string& bytes);

// Read a whole file; DataError naming the path when it cannot be read.
std::string read_file(const std::string& path);

}  // namespace tulip
