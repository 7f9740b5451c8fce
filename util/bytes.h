// Integers written into byte strings at a given place, least or most
// significant byte first (file and packet headers).
#pragma once
#include <cstddef>
#include <cstdint>
#include <string>

namespace tulip {

inline void put_le(std::string& s, size_t at, uint64_t v, int bytes) {
  for (int i = 0; i < bytes; ++i) s[at + size_t(i)] = char((v >> (8 * i)) & 0xff);
}

inline void put_be(std::string& s, size_t at, uint64_t v, int bytes) {
  for (int i = 0; i < bytes; ++i) s[at + size_t(i)] = char((v >> (8 * (bytes - 1 - i))) & 0xff);
}

}  // namespace tulip
