// Window attention of the fast inference engine on raw buffers: for each
// (window, head) unit, softmax(q k^T + bias + mask) v with q already scaled,
// q, k, v read straight out of the qkv GEMM's rows.
#pragma once
#include <cstdint>

namespace tulip::kernels {

struct AttnArgs {
  const float* qkv;    // (windows*N) x 3C
  const float* bias;   // heads x N x N
  const float* mask;   // nW x N x N or null
  const float* drop;   // windows x heads x N x N keep mask (0/1) or null
  float drop_scale;
  float* out;          // (windows*N) x C
  int64_t n, c, heads, hd, nw;
  int64_t w0 = 0;      // global index of the first window (selects its mask)
};

// Units [lo, hi) of `a`: the AVX2 + FMA kernel for 16-token windows of 32-wide
// heads (the reference's shapes), a fixed-size one for 4 tokens of 8-wide
// heads (ILN's), a generic one elsewhere.
void run_attention(const AttnArgs& a, int64_t lo, int64_t hi);

}  // namespace tulip::kernels
