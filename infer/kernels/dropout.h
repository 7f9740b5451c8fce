// Dropout masks drawn from a counter-based generator (splitmix64 of the
// element's index): the same seed gives the same mask whatever the thread
// split, and a draw costs a few multiplies instead of LibTorch's per-element
// generator call (which took ~40% of a LiDAR-SR MC pass here).
#pragma once
#include <cstdint>

namespace tulip::kernels {

// Whether element i of a mask of `seed` is kept with probability `keep`
// (threshold = keep * 2^32, from keep_threshold).
uint64_t keep_threshold(double keep);

// Elements [lo, hi) of x: x[i] * scale where kept, else 0.
void dropout_f32(float* x, int64_t lo, int64_t hi, uint64_t seed, uint64_t threshold, float scale);
// The same on bfloat16 bits (scaled in fp32, rounded to nearest even).
void dropout_bf16(uint16_t* x, int64_t lo, int64_t hi, uint64_t seed, uint64_t threshold, float scale);

}  // namespace tulip::kernels
