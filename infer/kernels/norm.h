// LayerNorm over rows of a row-major matrix on raw buffers, the fast
// engine's form of torch::layer_norm over the last dimension (biased
// variance, eps inside the square root), written in bf16 for the next bf16
// product to read, so the normalized rows are never stored in fp32.
#pragma once
#include <cstdint>

namespace tulip::kernels {

struct NormArgs {
  const float* x;  // rows x c
  int64_t c;
  const float* weight;  // c
  const float* bias;    // c
  float eps;
};

// Rows [lo, hi) of a.x normalized into out (same layout), rounded to bf16
// (nearest even).
void layer_norm_rows_bf16(const NormArgs& a, int64_t lo, int64_t hi, uint16_t* out);

}  // namespace tulip::kernels
