#include <gtest/gtest.h>

#include "eval/baselines.h"
#include "lidar/npy.h"
#include "util/error.h"

using namespace tulip;

namespace {
std::vector<float> kept_rows(const std::vector<float>& img, int rows, int cols, int f) {
  std::vector<float> low;
  for (int r = 0; r < rows; r += f) low.insert(low.end(), img.begin() + r * cols, img.begin() + (r + 1) * cols);
  return low;
}
}  // namespace

TEST(Baselines, BilinearReproducesLinearRampExactly) {
  // Values on a dyadic grid: every interpolated value is exact in float32.
  const int rows = 32, cols = 8, f = 4;
  std::vector<float> img(rows * cols);
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < cols; ++c) img[r * cols + c] = 0.25f * float(r) + float(c);
  const auto up = upsample_rows(kept_rows(img, rows, cols, f), rows / f, cols, f, Interp::Bilinear);
  ASSERT_EQ(up.size(), img.size());
  for (int r = 0; r <= rows - f; ++r)  // up to the last kept row
    for (int c = 0; c < cols; ++c) EXPECT_EQ(up[r * cols + c], img[r * cols + c]) << r << "," << c;
  for (int r = rows - f + 1; r < rows; ++r)  // past it: the last kept row repeats
    for (int c = 0; c < cols; ++c) EXPECT_EQ(up[r * cols + c], img[(rows - f) * cols + c]);
}

TEST(Baselines, BicubicReproducesRampAwayFromBorders) {
  const int rows = 32, cols = 4, f = 4;
  std::vector<float> img(rows * cols);
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < cols; ++c) img[r * cols + c] = 0.5f * float(r) - float(c);
  const auto up = upsample_rows(kept_rows(img, rows, cols, f), rows / f, cols, f, Interp::Bicubic);
  for (int r = f; r <= rows - 2 * f; ++r)  // needs kept rows on both sides
    for (int c = 0; c < cols; ++c) EXPECT_NEAR(up[r * cols + c], img[r * cols + c], 1e-5) << r;
}

TEST(Baselines, NearestCopiesClosestKeptRow) {
  const std::vector<float> low = {1, 1, 2, 2, 3, 3};  // 3 rows x 2 cols
  const auto up = upsample_rows(low, 3, 2, 4, Interp::Nearest);
  const float expect[12] = {1, 1, 2, 2, 2, 2, 3, 3, 3, 3, 3, 3};  // ties go to the next kept row
  for (int r = 0; r < 12; ++r) EXPECT_EQ(up[r * 2], expect[r]) << r;
}

TEST(Baselines, BilinearMatchesReferenceFixtureBitForBit) {
  const std::string dir = std::string(TULIP_FIXTURES) + "/metrics/simulated_bilinear/";
  const NpyArray gt = read_npy(dir + "gt_64x1024.npy"), pred = read_npy(dir + "pred_64x1024.npy");
  const auto up = upsample_rows(kept_rows(gt.data, 64, 1024, 4), 16, 1024, 4, Interp::Bilinear);
  ASSERT_EQ(up.size(), pred.data.size());
  size_t differing = 0;
  for (size_t i = 0; i < up.size(); ++i) differing += up[i] != pred.data[i];
  EXPECT_EQ(differing, 0u);
}

TEST(Baselines, BadArguments) {
  EXPECT_THROW(interp_from_name("lanczos"), UsageError);
  EXPECT_EQ(interp_from_name("bicubic"), Interp::Bicubic);
  EXPECT_THROW(upsample_rows({1, 2, 3}, 2, 2, 4, Interp::Bilinear), UsageError);
  EXPECT_THROW(upsample_rows({1, 2}, 1, 2, 0, Interp::Bilinear), UsageError);
}
