// Counter-based randomness: every random choice of the data pipeline is a pure
// function of (seed, epoch, index), so results never depend on thread count,
// scheduling or how samples are spread over ranks. Portable (no std::
// distributions, whose output differs between standard libraries).
#pragma once
#include <cstdint>

namespace tulip {

// SplitMix64 finalizer: a bijective 64-bit mix.
inline uint64_t mix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

// One 64-bit value per key tuple; `stream` separates independent draws.
inline uint64_t hash_key(uint64_t seed, uint64_t epoch, uint64_t index, uint64_t stream) {
  return mix64(mix64(mix64(mix64(seed) ^ epoch) ^ index) ^ stream);
}

// Uniform integer in [0, n) from a 64-bit value (multiply-shift, n > 0).
inline uint64_t below(uint64_t r, uint64_t n) {
  return uint64_t((unsigned __int128)r * n >> 64);
}

}  // namespace tulip
