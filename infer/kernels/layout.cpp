#include "infer/kernels/layout.h"

#include <algorithm>
#include <cstring>

namespace tulip::kernels {

void pad_replicate_rows_wrap_cols(const void* src, void* dst, int64_t H, int64_t W, int64_t C, size_t elem,
                                  int64_t ph, int64_t pw, int64_t lo, int64_t hi) {
  const int64_t Ho = H + 2 * ph, Wo = W + 2 * pw;
  const size_t pixel = size_t(C) * elem, in_row = size_t(W) * pixel, out_row = size_t(Wo) * pixel;
  const auto* s = static_cast<const unsigned char*>(src);
  auto* d = static_cast<unsigned char*>(dst);
  for (int64_t r = lo; r < hi; ++r) {
    const int64_t b = r / Ho, y = std::clamp<int64_t>(r % Ho - ph, 0, H - 1);
    const unsigned char* from = s + (size_t(b) * H + size_t(y)) * in_row;
    unsigned char* to = d + size_t(r) * out_row;
    std::memcpy(to, from + size_t(W - pw) * pixel, size_t(pw) * pixel);  // left edge: the last columns
    std::memcpy(to + size_t(pw) * pixel, from, in_row);
    std::memcpy(to + size_t(pw) * pixel + in_row, from, size_t(pw) * pixel);  // right edge: the first columns
  }
}

void interleave_phases(const void* src, void* dst, const PhaseLayout& l, size_t elem, int64_t lo, int64_t hi) {
  const size_t pixel = size_t(l.C) * elem, src_pixel = size_t(l.ph * l.pw) * pixel;
  const auto* s = static_cast<const unsigned char*>(src);
  auto* d = static_cast<unsigned char*>(dst);
  for (int64_t r = lo; r < hi; ++r) {  // r = (b H + h) ph + i
    const int64_t i = r % l.ph, bh = r / l.ph, b = bh / l.H, h = bh % l.H;
    const unsigned char* from = s + ((size_t(b) * l.Hs + size_t(l.sr + h)) * l.Ws + size_t(l.sc)) * src_pixel +
                                size_t(i * l.pw) * pixel;
    unsigned char* to = d + size_t(r) * size_t(l.W * l.pw) * pixel;
    for (int64_t w = 0; w < l.W; ++w, from += src_pixel, to += size_t(l.pw) * pixel)
      std::memcpy(to, from, size_t(l.pw) * pixel);  // phases (i, 0..pw) sit side by side in both
  }
}

}  // namespace tulip::kernels
