#include "infer/kernels/dropout.h"

#include <cmath>
#include <cstring>

#include "util/simd.h"

namespace tulip::kernels {

namespace {

// The high 32 bits of splitmix64's output for counter i.
inline uint64_t draw(uint64_t seed, uint64_t i) {
  uint64_t z = seed + (i + 1) * 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return (z ^ (z >> 31)) >> 32;
}

inline float bf16_bits_to_float(uint16_t b) {
  const uint32_t u = uint32_t(b) << 16;
  float f;
  std::memcpy(&f, &u, 4);
  return f;
}

inline uint16_t float_to_bf16_bits(float f) {
  uint32_t u;
  std::memcpy(&u, &f, 4);
  return uint16_t((u + 0x7FFFu + ((u >> 16) & 1u)) >> 16);  // no NaN here: finite inputs times a finite scale
}

}  // namespace

uint64_t keep_threshold(double keep) {
  if (!(keep > 0)) return 0;
  if (keep >= 1) return uint64_t(1) << 32;
  return uint64_t(std::ldexp(keep, 32));
}

TULIP_CLONES
void dropout_f32(float* x, int64_t lo, int64_t hi, uint64_t seed, uint64_t threshold, float scale) {
  for (int64_t i = lo; i < hi; ++i) x[i] = draw(seed, uint64_t(i)) < threshold ? x[i] * scale : 0.f;
}

TULIP_CLONES
void dropout_bf16(uint16_t* x, int64_t lo, int64_t hi, uint64_t seed, uint64_t threshold, float scale) {
  for (int64_t i = lo; i < hi; ++i)
    x[i] = draw(seed, uint64_t(i)) < threshold ? float_to_bf16_bits(bf16_bits_to_float(x[i]) * scale) : 0;
}

}  // namespace tulip::kernels
