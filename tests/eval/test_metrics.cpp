#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "eval/metrics.h"
#include "eval/summary.h"
#include "lidar/npy.h"
#include "lidar/projection.h"
#include "util/error.h"

using namespace tulip;

namespace {
const std::string kDir = std::string(TULIP_FIXTURES) + "/metrics/simulated_bilinear/";

void expect_rel(double got, double want, const char* name) {
  EXPECT_NEAR(got, want, 1e-4 * std::fabs(want)) << name;
}
}  // namespace

TEST(Metrics, OfficialProtocolMatchesReferenceFixture) {
  const NpyArray gt = read_npy(kDir + "gt_64x1024.npy"), pred = read_npy(kDir + "pred_64x1024.npy");
  nlohmann::json expected;
  std::ifstream(kDir + "expected.json") >> expected;
  const auto& e = expected["metrics"];
  const FrameMetrics m = evaluate_frame(gt.data.data(), pred.data.data(), builtin_profile("kitti"), 4);
  expect_rel(m.all.mae_normalized, e["mae_normalized"], "mae_normalized");
  expect_rel(m.all.mae_m, e["mae_m"], "mae_m");
  expect_rel(m.all.chamfer_sq_m2, e["chamfer_sq_m2"], "chamfer_sq_m2");
  expect_rel(m.all.iou, e["iou"], "iou");
  expect_rel(m.all.precision, e["precision"], "precision");
  expect_rel(m.all.recall, e["recall"], "recall");
  expect_rel(m.all.f1, e["f1"], "f1");
  EXPECT_EQ(m.all.pixels, 64u * 1024u);
  EXPECT_EQ(m.all.gt_points, 64u * 1024u);
  EXPECT_EQ(m.all.pred_points, 64u * 1024u);
}

namespace {
// A kitti frame: column blocks at 5, 15, 25 and 45 m, and a no-return block.
std::vector<float> block_image(const SensorProfile& p) {
  const float ranges_m[5] = {5.f, 15.f, 25.f, 45.f, 0.f};
  std::vector<float> img(size_t(p.rows) * p.cols);
  for (int r = 0; r < p.rows; ++r)
    for (int c = 0; c < p.cols; ++c) img[size_t(r) * p.cols + c] = ranges_m[c * 5 / p.cols] / p.max_range;
  return img;
}
size_t block_pixels(const SensorProfile& p, int block) {
  size_t n = 0;
  for (int c = 0; c < p.cols; ++c) n += (c * 5 / p.cols) == block;
  return n * p.rows;
}
}  // namespace

TEST(Metrics, PerfectPredictionScoresPerfectInBothProtocols) {
  const SensorProfile p = builtin_profile("kitti");
  const auto gt = block_image(p);
  for (Protocol proto : {Protocol::Official, Protocol::Valid}) {
    const FrameMetrics m = evaluate_frame(gt.data(), gt.data(), p, 4, proto);
    EXPECT_EQ(m.all.mae_m, 0.0);
    EXPECT_EQ(m.all.chamfer_sq_m2, 0.0);
    EXPECT_EQ(m.all.iou, 1.0);
    EXPECT_EQ(m.all.f1, 1.0);
    for (const Scores& b : m.bins) {
      EXPECT_EQ(b.mae_m, 0.0);
      EXPECT_EQ(b.iou, 1.0);
    }
  }
}

TEST(Metrics, RangeBinsFollowGroundTruthRange) {
  const SensorProfile p = builtin_profile("kitti");
  const auto gt = block_image(p);
  auto pred = gt;
  // Move the 15 m block 2 m back: only the 10-20 and 0-30 bins see an error.
  for (size_t i = 0; i < pred.size(); ++i)
    if (std::fabs(gt[i] * p.max_range - 15.f) < 0.01f) pred[i] = 17.f / p.max_range;
  const FrameMetrics m = evaluate_frame(gt.data(), pred.data(), p, 4, Protocol::Valid);
  const auto& bins = range_bins();
  ASSERT_EQ(m.bins.size(), bins.size());
  ASSERT_EQ(bins[1].name, "10-20m");
  for (int b = 0; b < 4; ++b) EXPECT_EQ(m.bins[b].pixels, block_pixels(p, b)) << bins[b].name;
  EXPECT_EQ(m.bins[4].pixels, block_pixels(p, 0) + block_pixels(p, 1) + block_pixels(p, 2));
  EXPECT_EQ(m.all.pixels, m.bins[4].pixels + m.bins[3].pixels);  // no-return pixels: in no bin
  for (int b : {0, 2, 3}) {
    EXPECT_EQ(m.bins[b].mae_m, 0.0) << bins[b].name;
    EXPECT_EQ(m.bins[b].chamfer_sq_m2, 0.0) << bins[b].name;
    EXPECT_EQ(m.bins[b].iou, 1.0) << bins[b].name;
  }
  // The MAE is taken before rows 0, 4, ... are restored: every pixel is 2 m off.
  EXPECT_NEAR(m.bins[1].mae_m, 2.0, 1e-4);
  EXPECT_GT(m.bins[1].chamfer_sq_m2, 0.0);
  EXPECT_LT(m.bins[1].iou, 1.0);
  EXPECT_GT(m.bins[4].mae_m, 0.0);
  EXPECT_LT(m.bins[4].mae_m, m.bins[1].mae_m);
}

TEST(Metrics, ProtocolsDifferOnDroppedPixels) {
  const SensorProfile p = builtin_profile("kitti");
  const auto gt = block_image(p);
  auto pred = gt;
  pred[size_t(1) * p.cols + 0] = 0.01f;  // below 2/80: dropped to 0 by the valid interval
  pred[size_t(2) * p.cols + 1] = 1.5f;   // above 1: dropped
  pred[size_t(4) * p.cols + 2] = 0.f;    // an input row: restored from the gt
  const FrameMetrics off = evaluate_frame(gt.data(), pred.data(), p, 4, Protocol::Official);
  const FrameMetrics val = evaluate_frame(gt.data(), pred.data(), p, 4, Protocol::Valid);
  const size_t n = size_t(p.rows) * p.cols, no_return = block_pixels(p, 4);
  EXPECT_EQ(off.all.pixels, n);
  EXPECT_EQ(off.all.gt_points, n);
  EXPECT_EQ(off.all.pred_points, n);  // the dropped pixels sit at the origin
  EXPECT_EQ(val.all.pixels, n - no_return);
  EXPECT_EQ(val.all.gt_points, n - no_return);
  EXPECT_EQ(val.all.pred_points, n - no_return - 2);
  // All three lie in the 5 m block: 5 m error each, the input-row one too
  // (the MAE is taken before the rows are restored).
  EXPECT_NEAR(off.all.mae_m, 15.0 / double(n), 1e-6);
  EXPECT_NEAR(val.all.mae_m, 15.0 / double(n - no_return), 1e-6);
  EXPECT_EQ(val.bins[0].pred_points, val.bins[0].gt_points - 2);
  // With MC dropout the kitti interval is [0, 1]: 0.01 is kept.
  const FrameMetrics mc = evaluate_frame(gt.data(), pred.data(), p, 4, Protocol::Valid, true);
  EXPECT_EQ(mc.all.pred_points, n - no_return - 1);
}

TEST(Metrics, InputRowsAreRestoredAfterMae) {
  const SensorProfile p = builtin_profile("kitti");
  const auto gt = block_image(p);
  auto pred = gt;
  for (int c = 0; c < p.cols; ++c) pred[c] = 0.f;  // row 0 wrong: counts in the MAE only
  const FrameMetrics m = evaluate_frame(gt.data(), pred.data(), p, 4);
  EXPECT_GT(m.all.mae_m, 0.0);
  EXPECT_EQ(m.all.chamfer_sq_m2, 0.0);
  EXPECT_EQ(m.all.iou, 1.0);
}

TEST(Metrics, NonFiniteAndBadFactorRejected) {
  const SensorProfile p = builtin_profile("kitti");
  auto gt = block_image(p);
  auto pred = gt;
  pred[77] = NAN;
  EXPECT_THROW(evaluate_frame(gt.data(), pred.data(), p, 4), DataError);
  EXPECT_THROW(evaluate_frame(gt.data(), gt.data(), p, 5), UsageError);
  EXPECT_THROW(protocol_from_name("strict"), UsageError);
}

TEST(Summary, MeanStdSkipsUndefinedAndWritesJson) {
  FrameMetrics a, b;
  a.all.iou = 0.2;
  b.all.iou = 0.4;
  a.all.mae_m = 1.0;  // b's MAE undefined (NaN)
  a.bins.resize(range_bins().size());
  b.bins.resize(range_bins().size());
  const Summary s = summarize({a, b});
  EXPECT_EQ(s.frames, 2u);
  EXPECT_DOUBLE_EQ(find_stat(s.all, "iou").mean, 0.3);
  EXPECT_NEAR(find_stat(s.all, "iou").std, 0.1, 1e-12);
  EXPECT_EQ(find_stat(s.all, "mae_m").n, 1u);
  EXPECT_DOUBLE_EQ(find_stat(s.all, "mae_m").mean, 1.0);
  EXPECT_EQ(find_stat(s.bins[0], "iou").n, 0u);
  const auto j = to_json(s);
  EXPECT_TRUE(j["bins"]["0-10m"]["iou"]["mean"].is_null());
  EXPECT_DOUBLE_EQ(j["all"]["iou"]["mean"].get<double>(), 0.3);
  EXPECT_TRUE(to_json(b)["all"]["mae_m"].is_null());
  EXPECT_THROW(find_stat(s.all, "psnr"), UsageError);
}
