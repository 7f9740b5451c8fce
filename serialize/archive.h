// torch.save archives: a zip of `<name>/data.pkl` (pickle protocol 2),
// `<name>/data/<key>` raw storages and `<name>/version`. Every record is
// checked against the zip directory (method, size, CRC-32) before use.
#pragma once
#include <string>
#include <string_view>

#include "serialize/pickle.h"

namespace tulip {

// The unpickled root of a torch.save archive. DataError naming `path` for a
// missing, corrupt, truncated or unsupported file. A regular file is read
// where its records lie (never whole); a pipe is read whole first.
pickle::Value read_torch_archive(const std::string& path);
// Parse an archive held in memory (`name` is used in messages).
pickle::Value parse_torch_archive(std::string_view bytes, const std::string& name);
// Atomic write (temporary + rename) of `root` as a torch.save archive.
void write_torch_archive(const std::string& path, const pickle::Value& root);
std::string encode_torch_archive(const pickle::Value& root, const std::string& archive_name = "archive");

}  // namespace tulip
