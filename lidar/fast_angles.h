// Angle helpers of the scan code. atan2 in float to about 1e-5 rad, several
// times faster than std::atan2: for angles that bin points (rows, columns,
// rings), where the error is far below a bin. Exact binning rules keep their
// own path near bin edges.
#pragma once
#include <algorithm>
#include <cmath>

namespace tulip {

// Odd minimax polynomial on [0, 1] and octant folding. Always inlined: loops
// over it are compiled per instruction set (target_clones), and a call would
// stop them from vectorizing.
__attribute__((always_inline)) inline float fast_atan2(float y, float x) {
  const float ax = std::fabs(x), ay = std::fabs(y);
  const float mx = std::max(ax, ay), mn = std::min(ax, ay);
  const float t = mx > 0.f ? mn / mx : 0.f, t2 = t * t;
  float r = t * (0.99997726f + t2 * (-0.33262347f + t2 * (0.19354346f + t2 * (-0.11643287f + t2 * (0.05265332f + t2 * -0.01172120f)))));
  if (ay > ax) r = 1.57079637f - r;
  if (x < 0.f) r = 3.14159274f - r;
  return y < 0.f ? -r : r;
}

// The same in degrees.
__attribute__((always_inline)) inline float fast_atan2_deg(float y, float x) { return fast_atan2(y, x) * (180.f / 3.14159265f); }

// sin and cos of an angle in degrees, in float to 1.2e-7 absolute: quarter
// turns taken off in double, so the rest is exact, then minimax polynomials
// on [-45, 45] degrees. For coordinates stored as floats.
__attribute__((always_inline)) inline void fast_sincos_deg(double deg, float& sin_out, float& cos_out) {
  const double q = std::floor(deg * (1.0 / 90) + 0.5);
  const float x = float((deg - 90 * q) * (3.14159265358979323846 / 180)), x2 = x * x;
  const float s = x + x * x2 * (-1.6666654611e-1f + x2 * (8.3321608736e-3f + x2 * -1.9515295891e-4f));
  const float c = 1.f - 0.5f * x2 +
                  x2 * x2 * (4.166664568298827e-2f + x2 * (-1.388731625493765e-3f + x2 * 2.443315711809948e-5f));
  // deg = x + 90 k: k = 1 turns (s, c) into (c, -s), k = 2 into (-s, -c), k = 3 into (-c, s).
  const int k = int(q - 4 * std::floor(q * 0.25));
  const float s1 = (k & 1) ? c : s, c1 = (k & 1) ? s : c;
  sin_out = (k & 2) ? -s1 : s1;
  cos_out = ((k + 1) & 2) ? -c1 : c1;
}

// Degrees into [0, 360) as fmod(d, 360) and a turn added to a negative rest
// give them, without fmod's cost where d is within a turn of that range.
inline double mod360(double d) {
  if (d >= 0 && d < 360) return d;
  if (d >= 360 && d < 720) return d - 360;
  if (d > -360 && d < 0) return d + 360;
  d = std::fmod(d, 360.0);
  return d < 0 ? d + 360 : d;
}

}  // namespace tulip
