#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "data/transforms.h"
#include "util/error.h"

using namespace tulip;

namespace {
Image row_image(const std::vector<float>& v) {
  Image im(1, int(v.size()));
  im.data = v;
  return im;
}
}  // namespace

TEST(Transforms, ReferenceChainPerProfile) {
  Transform k = reference_transform(builtin_profile("kitti"), 4);
  EXPECT_FALSE(k.filter);  // kitti: values as stored
  EXPECT_EQ(k.max_range, 80.f);
  EXPECT_EQ(k.factor, 4);
  EXPECT_TRUE(k.log);

  Transform d = reference_transform(builtin_profile("durlar"), 4, false);
  EXPECT_TRUE(d.filter);
  EXPECT_EQ(d.max_range, 120.f);
  EXPECT_EQ(d.keep_min, 0.3f / 120.f);
  EXPECT_EQ(d.keep_max, 1.f);
  EXPECT_FALSE(d.log);

  Transform c = reference_transform(builtin_profile("carla", 32, 2048), 2);
  EXPECT_TRUE(c.filter);
  EXPECT_EQ(c.max_range, 80.f);
  EXPECT_EQ(c.keep_min, 2.f / 80.f);

  SensorProfile custom;  // a custom profile filters to its own valid interval
  custom.model = BeamModel::Uniform;
  custom.rows = 32;
  custom.max_range = 100.f;
  custom.valid_min = 0.01f;
  Transform u = reference_transform(custom, 2);
  EXPECT_TRUE(u.filter);
  EXPECT_EQ(u.max_range, 100.f);
  EXPECT_EQ(u.keep_min, 0.01f);
  EXPECT_EQ(u.keep_max, 1.f);

  EXPECT_THROW(reference_transform(builtin_profile("kitti"), 3), UsageError);
}

TEST(Transforms, KittiScalesWithoutFilter) {
  Image im = row_image({0.f, 1.f, 40.f, 80.f, 100.f});
  normalize(im, reference_transform(builtin_profile("kitti"), 4));
  const float s = 1.f / 80.f;
  EXPECT_EQ(im.data, (std::vector<float>{0.f, 1.f * s, 40.f * s, 80.f * s, 100.f * s}));
}

TEST(Transforms, DurlarAndCarlaFilterToValidInterval) {
  const float sd = 1.f / 120.f;
  Image d = row_image({0.f, 0.29f, 0.3f, 60.f, 120.f, 121.f});
  normalize(d, reference_transform(builtin_profile("durlar"), 4));
  EXPECT_EQ(d.data, (std::vector<float>{0.f, 0.f, 0.3f * sd, 60.f * sd, 120.f * sd, 0.f}));

  const float sc = 1.f / 80.f;
  Image c = row_image({1.9f, 2.f, 50.f, 80.f, 80.5f, NAN});
  normalize(c, reference_transform(builtin_profile("carla"), 4));
  EXPECT_EQ(c.data, (std::vector<float>{0.f, 2.f * sc, 50.f * sc, 80.f * sc, 0.f, 0.f}));
}

TEST(Transforms, LogIsLog1pOnlyWhenOn) {
  Transform t;
  Image im = row_image({0.f, 0.5f, 1.f});
  to_network(im, t);
  EXPECT_EQ(im.data, (std::vector<float>{0.f, std::log1p(0.5f), std::log1p(1.f)}));
  t.log = false;
  Image lin = row_image({0.25f});
  to_network(lin, t);
  EXPECT_EQ(lin.data[0], 0.25f);
}

TEST(Transforms, KeepRowsTakesEveryFthFromZero) {
  Image im(8, 3);
  for (int r = 0; r < 8; ++r)
    for (int c = 0; c < 3; ++c) im.data[r * 3 + c] = float(10 * r + c);
  Image low = keep_rows(im, 4);
  ASSERT_EQ(low.rows, 2);
  ASSERT_EQ(low.cols, 3);
  EXPECT_EQ(low.data, (std::vector<float>{0, 1, 2, 40, 41, 42}));
  EXPECT_EQ(keep_rows(im, 1).data, im.data);
  EXPECT_THROW(keep_rows(im, 3), UsageError);
}

TEST(Transforms, WindowRollsLikeTorchAndCrops) {
  Image im = row_image({0, 1, 2, 3, 4});
  EXPECT_EQ(apply_window(im, {2, 0, 0}).data, (std::vector<float>{3, 4, 0, 1, 2}));   // torch.roll(x, 2)
  EXPECT_EQ(apply_window(im, {-1, 0, 0}).data, (std::vector<float>{1, 2, 3, 4, 0}));  // torch.roll(x, -1)
  EXPECT_EQ(apply_window(im, {0, 1, 3}).data, (std::vector<float>{1, 2, 3}));
  EXPECT_EQ(apply_window(im, {1, 3, 3}).data, (std::vector<float>{2, 3, 4}));  // roll then crop at 3
  EXPECT_EQ(apply_window(im, {0, 0, 0}).data, im.data);
  EXPECT_THROW(apply_window(im, {0, 0, 6}), UsageError);
}

TEST(Transforms, TrainWindowIsAFunctionOfSeedEpochIndex) {
  Transform t;
  t.roll = true;
  t.crop_width = 256;
  std::set<int> shifts, offsets;
  for (size_t i = 0; i < 200; ++i) {
    Window a = train_window(t, 1024, 7, 3, i), b = train_window(t, 1024, 7, 3, i);
    EXPECT_EQ(a.shift, b.shift);
    EXPECT_EQ(a.offset, b.offset);
    EXPECT_EQ(a.width, 256);
    EXPECT_GE(a.shift, 0);
    EXPECT_LT(a.shift, 1024);
    EXPECT_GE(a.offset, 0);
    EXPECT_LE(a.offset, 1024 - 256);
    shifts.insert(a.shift);
    offsets.insert(a.offset);
  }
  EXPECT_GT(shifts.size(), 150u);  // actually random across samples
  EXPECT_GT(offsets.size(), 150u);
  int same = 0;
  for (size_t i = 0; i < 200; ++i) same += train_window(t, 1024, 7, 4, i).shift == train_window(t, 1024, 7, 3, i).shift;
  EXPECT_LT(same, 5);  // another epoch, other draws

  Transform plain;  // no roll, no crop: identity
  Window w = train_window(plain, 1024, 7, 3, 5);
  EXPECT_EQ(w.shift, 0);
  EXPECT_EQ(w.offset, 0);
  EXPECT_EQ(w.width, 0);
}

TEST(Transforms, EvalWindowIsCentredWithoutRoll) {
  Transform t;
  t.roll = true;
  t.crop_width = 256;
  Window w = eval_window(t, 1024);
  EXPECT_EQ(w.shift, 0);
  EXPECT_EQ(w.offset, 384);
  EXPECT_EQ(w.width, 256);
}

TEST(Transforms, UpsamplingFactor) {
  EXPECT_EQ(upsampling_factor(16, 1024, 64, 1024), 4);
  EXPECT_EQ(upsampling_factor(32, 2048, 128, 2048), 4);
  EXPECT_EQ(upsampling_factor(64, 1024, 64, 1024), 1);
  EXPECT_THROW(upsampling_factor(16, 512, 64, 1024), UsageError);
  EXPECT_THROW(upsampling_factor(24, 1024, 64, 1024), UsageError);
  EXPECT_THROW(upsampling_factor(0, 1024, 64, 1024), UsageError);
}
