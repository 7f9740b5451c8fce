// Random numbers for the simulator. Scene generation draws from a sequential
// stream; per-pixel effects hash (seed, pixel, salt) so that a scan's bytes do
// not depend on how pixels are split among threads.
#pragma once
#include <cmath>
#include <cstdint>

namespace tulip {

inline uint64_t mix64(uint64_t z) {  // splitmix64 finalizer
  z += 0x9e3779b97f4a7c15ull;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

inline uint64_t hash3(uint64_t a, uint64_t b, uint64_t c) { return mix64(mix64(mix64(a) ^ b) ^ c); }

// Uniform in [0, 1) from the top 24 bits (exact in float).
inline float unit_float(uint64_t h) { return float(h >> 40) * (1.f / 16777216.f); }

// Standard normal from one 64-bit hash (Box-Muller on its two halves).
inline float normal_from_hash(uint64_t h) {
  float u1 = (float((h >> 40) & 0xffffff) + 1.f) * (1.f / 16777217.f);
  float u2 = float((h >> 8) & 0xffffff) * (1.f / 16777216.f);
  return std::sqrt(-2.f * std::log(u1)) * std::cos(6.2831853f * u2);
}

// Approximately standard normal, cheaply: the sum of four 16-bit uniforms
// (Irwin-Hall), centred and scaled; tails end at +-3.46. For per-beam noise.
inline float fast_normal(uint64_t h) {
  const float s = float(h & 0xffff) + float((h >> 16) & 0xffff) + float((h >> 32) & 0xffff) + float(h >> 48);
  return (s * (1.f / 65536.f) - 2.f) * 1.7320508f;
}

struct Rng {
  uint64_t state;
  explicit Rng(uint64_t seed) : state(mix64(seed)) {}
  uint64_t next() { return mix64(state += 0x9e3779b97f4a7c15ull); }
  float uniform() { return unit_float(next()); }
  float uniform(float a, float b) { return a + (b - a) * uniform(); }
  int integer(int lo, int hi) { return lo + int(next() % uint64_t(hi - lo + 1)); }  // [lo, hi]
  bool chance(float p) { return uniform() < p; }
  float normal(float mean, float sd) { return mean + sd * normal_from_hash(next()); }
};

}  // namespace tulip
