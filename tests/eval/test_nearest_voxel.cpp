#include <gtest/gtest.h>

#include <random>

#include "eval/nearest.h"
#include "eval/voxel.h"
#include "util/error.h"

using namespace tulip;

namespace {
std::vector<float> random_cloud(size_t n, std::mt19937& rng, float extent) {
  std::uniform_real_distribution<float> u(-extent, extent);
  std::vector<float> p(3 * n);
  for (float& v : p) v = u(rng);
  return p;
}
}  // namespace

TEST(Nearest, KdTreeEqualsBruteForce) {
  std::mt19937 rng(7);
  for (size_t n : {1u, 5u, 300u, 2000u}) {
    auto q = random_cloud(n + 17, rng, 30.f), r = random_cloud(n, rng, 30.f);
    // Duplicates and origin copies, as in range-image clouds.
    for (int k = 0; k < 50; ++k) {
      q.insert(q.end(), {0.f, 0.f, 0.f});
      r.insert(r.end(), {0.f, 0.f, 0.f});
      r.insert(r.end(), r.begin(), r.begin() + 3);
    }
    const size_t nq = q.size() / 3, nr = r.size() / 3;
    EXPECT_EQ(nearest_sq_dist(q.data(), nq, r.data(), nr), nearest_sq_dist_brute(q.data(), nq, r.data(), nr));
  }
}

TEST(Nearest, ChamferOfKnownClouds) {
  const std::vector<float> a = {0, 0, 0, 1, 0, 0};
  const std::vector<float> b = {0, 0, 2};
  // a->b: 4 and 5 (mean 4.5); b->a: 4. Plain: (2 + sqrt 5)/2 + 2.
  const Chamfer c = chamfer(a.data(), 2, b.data(), 1);
  EXPECT_DOUBLE_EQ(c.sq_m2, 8.5);
  EXPECT_NEAR(c.m, (2 + std::sqrt(5.0)) / 2 + 2, 1e-6);
  EXPECT_DOUBLE_EQ(chamfer(a.data(), 2, a.data(), 2).sq_m2, 0.0);
  EXPECT_THROW(chamfer(a.data(), 2, b.data(), 0), UsageError);
}

TEST(Nearest, NonFiniteRejected) {
  const std::vector<float> a = {0, NAN, 0}, b = {0, 0, 0};
  EXPECT_THROW(nearest_sq_dist(a.data(), 1, b.data(), 1), DataError);
}

TEST(Voxel, HandMadeCases) {
  // Joint min is (0,0,0): gt occupies voxels (0,0,0), (1,0,0), (5,0,0);
  // pred occupies (0,0,0) (two points), (1,0,0), (0,3,0).
  const std::vector<float> gt = {0.f, 0.f, 0.f, 0.15f, 0.05f, 0.f, 0.55f, 0.f, 0.f};
  const std::vector<float> pred = {0.01f, 0.02f, 0.03f, 0.09f, 0.f, 0.f, 0.12f, 0.f, 0.f, 0.f, 0.35f, 0.f};
  const Occupancy o = occupancy(gt.data(), 3, pred.data(), 4, 0.1f);
  EXPECT_EQ(o.gt_voxels, 3u);
  EXPECT_EQ(o.pred_voxels, 3u);
  EXPECT_EQ(o.common, 2u);
  EXPECT_DOUBLE_EQ(o.iou, 2.0 / 4.0);
  EXPECT_DOUBLE_EQ(o.precision, 2.0 / 3.0);
  EXPECT_DOUBLE_EQ(o.recall, 2.0 / 3.0);
  EXPECT_NEAR(o.f1, 2.0 / 3.0, 1e-12);
}

TEST(Voxel, GridStartsAtJointMinimum) {
  // Shifting both clouds together changes nothing; the grid origin is the joint min.
  const std::vector<float> gt = {-1.f, -1.f, -1.f, -0.75f, -1.f, -1.f};
  const std::vector<float> pred = {-0.95f, -0.95f, -0.95f, -0.85f, -1.f, -1.f};
  const Occupancy o = occupancy(gt.data(), 2, pred.data(), 2, 0.1f);
  EXPECT_EQ(o.gt_voxels, 2u);    // x index 0 and 2
  EXPECT_EQ(o.pred_voxels, 2u);  // x index 0 and 1
  EXPECT_EQ(o.common, 1u);
  EXPECT_DOUBLE_EQ(o.iou, 1.0 / 3.0);
}

TEST(Voxel, EmptyAndDisjoint) {
  const std::vector<float> gt = {0, 0, 0}, pred = {10, 10, 10};
  const Occupancy o = occupancy(gt.data(), 1, pred.data(), 1);
  EXPECT_EQ(o.common, 0u);
  EXPECT_DOUBLE_EQ(o.iou, 0.0);
  EXPECT_DOUBLE_EQ(o.f1, 0.0);
  const Occupancy e = occupancy(gt.data(), 1, pred.data(), 0);
  EXPECT_DOUBLE_EQ(e.recall, 0.0);
  EXPECT_DOUBLE_EQ(e.precision, 0.0);
  EXPECT_THROW(occupancy(gt.data(), 1, pred.data(), 1, 0.f), UsageError);
}
