#include "eval/metrics.h"

#include <cmath>
#include <limits>

#include "eval/nearest.h"
#include "eval/voxel.h"
#include "lidar/prediction.h"
#include "lidar/projection.h"
#include "util/error.h"

namespace tulip {

Protocol protocol_from_name(const std::string& name) {
  if (name == "official") return Protocol::Official;
  if (name == "valid") return Protocol::Valid;
  throw UsageError("unknown protocol '" + name + "' (official, valid)");
}

const char* protocol_name(Protocol p) { return p == Protocol::Official ? "official" : "valid"; }

const std::vector<RangeBin>& range_bins() {
  static const std::vector<RangeBin> bins = {{"0-10m", 0.f, 10.f},
                                             {"10-20m", 10.f, 20.f},
                                             {"20-30m", 20.f, 30.f},
                                             {"30m+", 30.f, std::numeric_limits<float>::infinity()},
                                             {"0-30m", 0.f, 30.f}};
  return bins;
}

Scores::Scores() {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  mae_normalized = mae_m = chamfer_sq_m2 = chamfer_m = iou = precision = recall = f1 = nan;
}

std::vector<std::pair<std::string, double>> score_values(const Scores& s) {
  return {{"mae_normalized", s.mae_normalized},
          {"mae_m", s.mae_m},
          {"chamfer_sq_m2", s.chamfer_sq_m2},
          {"chamfer_m", s.chamfer_m},
          {"iou", s.iou},
          {"precision", s.precision},
          {"recall", s.recall},
          {"f1", s.f1},
          {"pixels", double(s.pixels)},
          {"gt_points", double(s.gt_points)},
          {"pred_points", double(s.pred_points)}};
}

namespace {

// Accumulates the pixels of one scored subset (the frame, or one range bin).
struct Subset {
  double abs_err = 0;
  size_t pixels = 0;
  std::vector<float> gt, pred;  // xyz triplets

  void add_pixel_error(float e) {
    abs_err += e;
    ++pixels;
  }
  static void add_point(std::vector<float>& cloud, const std::vector<float>& xyz, size_t i) {
    cloud.insert(cloud.end(), xyz.begin() + 3 * i, xyz.begin() + 3 * i + 3);
  }

  Scores score(float max_range, float voxel_m) const {
    Scores s;
    s.pixels = pixels;
    s.gt_points = gt.size() / 3;
    s.pred_points = pred.size() / 3;
    if (pixels > 0) {
      s.mae_normalized = abs_err / double(pixels);
      s.mae_m = s.mae_normalized * max_range;
    }
    if (s.gt_points > 0 && s.pred_points > 0) {
      const Chamfer c = chamfer(gt.data(), s.gt_points, pred.data(), s.pred_points);
      s.chamfer_sq_m2 = c.sq_m2;
      s.chamfer_m = c.m;
    }
    if (s.gt_points > 0 || s.pred_points > 0) {
      const Occupancy o = occupancy(gt.data(), s.gt_points, pred.data(), s.pred_points, voxel_m);
      s.iou = o.iou;
      s.precision = o.precision;
      s.recall = o.recall;
      s.f1 = o.f1;
    }
    return s;
  }
};

void check_image(const float* img, size_t n, const char* what) {
  for (size_t i = 0; i < n; ++i)
    if (!std::isfinite(img[i]))
      throw DataError(std::string(what) + ": non-finite value at pixel " + std::to_string(i));
}

}  // namespace

FrameMetrics evaluate_frame(const float* gt_norm, const float* pred_norm, const SensorProfile& high, int factor,
                            Protocol protocol, bool mc, float voxel_m) {
  const size_t n = size_t(high.rows) * high.cols;
  check_image(gt_norm, n, "ground truth");
  check_image(pred_norm, n, "prediction");
  const bool official = protocol == Protocol::Official;
  const std::vector<float> clipped = clip_prediction(pred_norm, high, mc);  // the MAE is taken here
  std::vector<float> pred = clipped;
  restore_input_rows(pred, gt_norm, high, factor);
  const std::vector<float> gt_xyz = unproject_normalized(gt_norm, high);
  const std::vector<float> pred_xyz = unproject_normalized(pred.data(), high);

  const auto& bins = range_bins();
  Subset all;
  std::vector<Subset> in_bin(bins.size());
  for (int r = 0; r < high.rows; ++r)
    for (int c = 0; c < high.cols; ++c) {
      const size_t px = size_t(r) * high.cols + c, pt = point_index(high, r, c);
      const float g = gt_norm[px], err = std::fabs(clipped[px] - g);
      const bool gt_return = g > 0.f, pred_kept = official || pred[px] > 0.f;
      if (official || gt_return) {
        all.add_pixel_error(err);
        Subset::add_point(all.gt, gt_xyz, pt);
      }
      if (pred_kept) Subset::add_point(all.pred, pred_xyz, pt);
      if (!gt_return) continue;
      const float range_m = g * high.max_range;
      for (size_t b = 0; b < bins.size(); ++b) {
        if (range_m < bins[b].lo_m || range_m >= bins[b].hi_m) continue;
        in_bin[b].add_pixel_error(err);
        Subset::add_point(in_bin[b].gt, gt_xyz, pt);
        if (pred_kept) Subset::add_point(in_bin[b].pred, pred_xyz, pt);
      }
    }
  FrameMetrics m;
  m.all = all.score(high.max_range, voxel_m);
  for (const Subset& s : in_bin) m.bins.push_back(s.score(high.max_range, voxel_m));
  return m;
}

}  // namespace tulip
