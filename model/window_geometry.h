// Shifted-window geometry shared by the LibTorch network and the fast
// inference engine, so that both cut the same regions.
#pragma once
#include <cstdint>

namespace tulip {

// Swin region of coordinate i on an axis of length len cut at -window and
// -shift; with no shift the axis is one region (what the reference's slices
// give).
inline int64_t swin_region(int64_t i, int64_t len, int64_t window, int64_t shift) {
  if (shift == 0) return 0;
  return i < len - window ? 0 : (i < len - shift ? 1 : 2);
}

}  // namespace tulip
