#include <gtest/gtest.h>

#include "infer/evaluate.h"
#include "util/error.h"

using namespace tulip;

namespace {
FrameMetrics frame(double mae, double iou, double cd) {
  FrameMetrics f;
  f.all.mae_m = mae;
  f.all.iou = iou;
  f.all.chamfer_sq_m2 = cd;
  return f;
}
}  // namespace

TEST(HeadToHead, CountsTheFramesEachMetricWins) {
  EvalResult r;
  r.methods = {"bilinear", "tulip"};
  r.frames = {{frame(1.0, 0.40, 1.0), frame(1.0, 0.40, 1.0), frame(1.0, 0.40, 1.0)},
              {frame(0.5, 0.45, 2.0), frame(2.0, 0.35, 0.5), frame(0.9, 0.40, 0.9)}};
  const HeadToHead h = head_to_head(r, "tulip", "bilinear");
  EXPECT_EQ(h.frames, 3u);
  EXPECT_EQ(h.mae, 2u);
  EXPECT_EQ(h.iou, 1u) << "a tie is not a win";
  EXPECT_EQ(h.chamfer, 2u);
  // Per-frame IoU differences +0.05, -0.05, 0: mean 0, sample sd 0.05.
  EXPECT_NEAR(h.iou_gain, 0.0, 1e-12);
  EXPECT_NEAR(h.iou_gain_sd, 0.05, 1e-9);
  const HeadToHead back = head_to_head(r, "bilinear", "tulip");
  EXPECT_EQ(back.mae, 1u);
  EXPECT_EQ(back.iou, 1u);
  EXPECT_NEAR(back.iou_gain_sd, 0.05, 1e-9);
  EXPECT_THROW(head_to_head(r, "tulip", "bicubic"), UsageError);
  // IoU differences +0.1 and +0.3: mean 0.2, sample sd sqrt(0.02).
  r.frames = {{frame(1.0, 0.40, 1.0), frame(1.0, 0.30, 1.0)}, {frame(1.0, 0.50, 1.0), frame(1.0, 0.60, 1.0)}};
  const HeadToHead g = head_to_head(r, "tulip", "bilinear");
  EXPECT_NEAR(g.iou_gain, 0.2, 1e-6);
  EXPECT_NEAR(g.iou_gain_sd, std::sqrt(0.02), 1e-6);
}
