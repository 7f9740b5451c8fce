// The angle helpers against the library's double-precision functions.
#include <gtest/gtest.h>

#include <cmath>

#include "lidar/fast_angles.h"

namespace tulip {
namespace {

constexpr double kPi = 3.14159265358979323846;

TEST(FastAngles, SinCosDegreesTo1e7OverTwoTurnsEachWay) {
  double worst = 0;
  for (long i = -720000; i <= 720000; ++i) {
    // Quarter turns exactly (where the quadrant changes) and angles between them.
    for (const double d : {i * 0.001, i * 0.001 + 3.3e-4, i * 90.0 / 720000 * 8}) {
      float s = 0, c = 0;
      fast_sincos_deg(d, s, c);
      const double a = d * kPi / 180;
      worst = std::max({worst, std::abs(s - std::sin(a)), std::abs(c - std::cos(a))});
      ASSERT_LE(std::abs(s - std::sin(a)), 1.2e-7) << d;
      ASSERT_LE(std::abs(c - std::cos(a)), 1.2e-7) << d;
    }
  }
  EXPECT_GT(worst, 0);  // float results: never exact everywhere
  float s = 1, c = 0;
  fast_sincos_deg(180, s, c);
  EXPECT_EQ(c, -1.f);
  EXPECT_LE(std::abs(s), 1e-7f);
}

TEST(FastAngles, Atan2DegreesAndMod360) {
  for (int i = 0; i < 3600; ++i) {
    const double a = (i * 0.1 - 180) * kPi / 180;
    for (const double r : {0.5, 80.0}) {
      const float y = float(r * std::sin(a)), x = float(r * std::cos(a));
      EXPECT_NEAR(fast_atan2_deg(y, x), std::atan2(double(y), double(x)) * 180 / kPi, 1e-3) << i;
    }
  }
  EXPECT_EQ(mod360(359.5), 359.5);
  EXPECT_EQ(mod360(360), 0);
  EXPECT_EQ(mod360(-0.25), 359.75);
  EXPECT_EQ(mod360(725), 5);
  EXPECT_EQ(mod360(-1085), 355);
}

}  // namespace
}  // namespace tulip
