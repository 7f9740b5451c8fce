// The prediction's post-processing: valid interval, measured rows put back,
// pixel -> point order, the cloud of the returned pixels.
#include <gtest/gtest.h>

#include <vector>

#include "lidar/prediction.h"
#include "lidar/projection.h"
#include "util/error.h"

using namespace tulip;

TEST(Prediction, ClipKeepsTheValidIntervalAndKittiMcKeepsZeroToOne) {
  SensorProfile p = builtin_profile("carla");
  std::vector<float> pred(size_t(p.rows) * p.cols, 0.5f);
  pred[0] = p.valid_min / 2;
  pred[1] = 1.5f;
  const std::vector<float> clipped = clip_prediction(pred.data(), p, false);
  EXPECT_EQ(clipped[0], 0.f);
  EXPECT_EQ(clipped[1], 0.f);
  EXPECT_EQ(clipped[2], 0.5f);
  const SensorProfile k = builtin_profile("kitti");
  std::vector<float> small(size_t(k.rows) * k.cols, 1e-4f);
  EXPECT_EQ(clip_prediction(small.data(), k, true)[0], 1e-4f);
}

TEST(Prediction, LowRowsGoWhereTheFullImagesRowsGo) {
  const SensorProfile p = builtin_profile("kitti");
  const int f = 4, w = p.cols;
  std::vector<float> full(size_t(p.rows) * w), low(size_t(p.rows / f) * w);
  for (size_t i = 0; i < full.size(); ++i) full[i] = float(i % 977) / 977.f;
  for (int r = 0; r < p.rows / f; ++r)
    for (int c = 0; c < w; ++c) low[size_t(r) * w + c] = full[size_t(r) * f * w + c];
  std::vector<float> a(full.size(), 0.25f), b = a;
  restore_input_rows(a, full.data(), p, f);
  restore_low_rows(b, low.data(), p, f);
  EXPECT_EQ(a, b);
  EXPECT_EQ(a[size_t(4) * w + 3], full[size_t(4) * w + 3]);
  EXPECT_EQ(a[size_t(5) * w + 3], 0.25f);
  EXPECT_THROW(restore_low_rows(b, low.data(), p, 3), UsageError);
}

TEST(Prediction, ReturnedPointsAreThePixelsWithARange) {
  for (const char* name : {"kitti", "durlar"}) {
    const SensorProfile p = builtin_profile(name);
    RangeImage im(p.rows, p.cols);
    im.at(2, 7) = 10.f;
    im.at(p.rows - 1, p.cols - 1) = 20.f;
    im.intensity[size_t(2) * p.cols + 7] = 0.5f;
    const PointCloud all = unproject(im, p), cloud = returned_points(im, p);
    ASSERT_EQ(cloud.size(), 2u) << name;
    EXPECT_TRUE(cloud.has_intensity);
    EXPECT_EQ(cloud.points[0].x, all.points[point_index(p, 2, 7)].x) << name;
    EXPECT_EQ(cloud.points[0].intensity, 0.5f) << name;
    EXPECT_EQ(cloud.points[1].z, all.points[point_index(p, p.rows - 1, p.cols - 1)].z) << name;
  }
}

TEST(Prediction, PointIndexMatchesUnprojectionOrder) {
  for (const char* name : {"kitti", "durlar", "carla"}) {
    const SensorProfile p = builtin_profile(name);
    const size_t n = size_t(p.rows) * p.cols;
    std::vector<float> img(n, 0.f);
    const auto base = unproject_normalized(img.data(), p);
    for (auto [r, c] : {std::pair{0, 0}, {3, 5}, {p.rows - 1, p.cols - 1}, {p.rows / 2, 17}}) {
      img.assign(n, 0.f);
      img[size_t(r) * p.cols + c] = 0.5f;
      const auto xyz = unproject_normalized(img.data(), p);
      size_t moved = n;
      for (size_t i = 0; i < n; ++i)
        if (xyz[3 * i] != base[3 * i] || xyz[3 * i + 1] != base[3 * i + 1] || xyz[3 * i + 2] != base[3 * i + 2])
          moved = i;
      EXPECT_EQ(point_index(p, r, c), moved) << name << " " << r << "," << c;
    }
  }
}

