#include "eval/baselines.h"

#include <algorithm>

#include "util/error.h"

namespace tulip {

Interp interp_from_name(const std::string& name) {
  if (name == "nearest") return Interp::Nearest;
  if (name == "bilinear") return Interp::Bilinear;
  if (name == "bicubic") return Interp::Bicubic;
  throw UsageError("unknown interpolation '" + name + "' (nearest, bilinear, bicubic)");
}

namespace {

// Keys cubic convolution with a = -0.5 (Catmull-Rom): reproduces linear ramps
// exactly, unlike the a = -0.75 of OpenCV / PyTorch, which overshoots them.
float cubic_weight(float x) {
  constexpr float a = -0.5f;
  x = x < 0 ? -x : x;
  if (x <= 1.f) return ((a + 2.f) * x - (a + 3.f)) * x * x + 1.f;
  if (x < 2.f) return ((a * x - 5.f * a) * x + 8.f * a) * x - 4.f * a;
  return 0.f;
}

}  // namespace

std::vector<float> upsample_rows(const std::vector<float>& low, int low_rows, int cols, int factor, Interp method) {
  if (low_rows < 1 || cols < 1 || factor < 1)
    throw UsageError("upsample_rows: rows, cols and factor must be positive");
  if (low.size() != size_t(low_rows) * cols) throw UsageError("upsample_rows: image size does not match rows x cols");
  const int rows = low_rows * factor;
  std::vector<float> out(size_t(rows) * cols);
  auto src = [&](int k) { return low.data() + size_t(std::clamp(k, 0, low_rows - 1)) * cols; };
  for (int r = 0; r < rows; ++r) {
    float* dst = out.data() + size_t(r) * cols;
    const int k = r / factor, j = r % factor;
    // Rows past the last kept one repeat it; kept rows are copied exactly.
    if (j == 0 || k == low_rows - 1) {
      std::copy(src(k), src(k) + cols, dst);
      continue;
    }
    const float t = float(j) / float(factor);
    if (method == Interp::Nearest) {
      const float* s = src(2 * j >= factor ? k + 1 : k);  // ties go down to the next kept row
      std::copy(s, s + cols, dst);
    } else if (method == Interp::Bilinear) {
      // a*(1-t) + b*t in float32, term by term: bit-identical to the reference's bilinear fixture.
      const float* a = src(k);
      const float* b = src(k + 1);
      const float wa = 1.f - t;
      for (int c = 0; c < cols; ++c) dst[c] = a[c] * wa + b[c] * t;
    } else {
      float w[4];
      for (int i = 0; i < 4; ++i) w[i] = cubic_weight(t - float(i - 1));
      const float* s[4] = {src(k - 1), src(k), src(k + 1), src(k + 2)};
      for (int c = 0; c < cols; ++c) dst[c] = w[0] * s[0][c] + w[1] * s[1][c] + w[2] * s[2][c] + w[3] * s[3][c];
    }
  }
  return out;
}

}  // namespace tulip
