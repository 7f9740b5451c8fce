// Layout copies of channels-last images on raw buffers (any element size):
// a B x H x W x C image is B * H rows of W * C elements.
#pragma once
#include <cstddef>
#include <cstdint>

namespace tulip::kernels {

// src B x H x W x C -> dst B x (H + 2 ph) x (W + 2 pw) x C: rows replicated
// at the top and bottom, columns wrapped around (a 360° scan's azimuth);
// ph <= H, pw <= W. Writes output rows [lo, hi) of the B * (H + 2 ph), so
// that callers split rows among threads.
void pad_replicate_rows_wrap_cols(const void* src, void* dst, int64_t H, int64_t W, int64_t C, size_t elem,
                                  int64_t ph, int64_t pw, int64_t lo, int64_t hi);

// The phases of a strided output computed side by side, put in place:
// src B x Hs x Ws x (ph * pw * C), of which rows [sr, sr + H) and columns
// [sc, sc + W) are taken, -> dst B x (H ph) x (W pw) x C with
// dst[b][h ph + i][w pw + j] = src[b][sr + h][sc + w][(i pw + j) C ...].
// Writes output rows [lo, hi) of the B * H * ph.
struct PhaseLayout {
  int64_t Hs, Ws, H, W, C, ph, pw, sr, sc;
};
void interleave_phases(const void* src, void* dst, const PhaseLayout& l, size_t elem, int64_t lo, int64_t hi);

}  // namespace tulip::kernels
