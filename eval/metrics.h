// Per-frame upsampling metrics (docs/reference.md, Evaluation protocol) and their range-bin breakdown.
//
// Protocols:
//  official  exactly the reference: predictions outside the profile's valid
//            interval -> 0; MAE over ALL pixels (zeros included), before the
//            measured rows are put back; then rows 0, f, 2f, ... of the
//            prediction are replaced by the input rows; every pixel of both
//            images becomes a point, no-return pixels included (kitti/carla:
//            at the origin). Numbers compare with the paper's tables.
//  valid     the physically meaningful variant: same clipping and row
//            restoring, but MAE over the pixels where the ground truth has a
//            return, and each cloud holds only its returned points (range > 0).
//
// Range bins: a pixel belongs to the bin holding its GROUND-TRUTH range
// (metres); pixels without a ground-truth return belong to no bin. A bin's
// scores use only its pixels: MAE over them, the gt cloud of their gt points,
// the predicted cloud of the predicted points at those same pixels (official:
// all of them, zeros included; valid: those with range > 0). So an edge pixel
// predicted far behind its true surface counts against the range it should have.
#pragma once
#include <cstddef>
#include <string>
#include <utility>
#include <vector>

#include "lidar/profile.h"

namespace tulip {

enum class Protocol { Official, Valid };
Protocol protocol_from_name(const std::string& name);  // "official" | "valid"; UsageError otherwise
const char* protocol_name(Protocol p);

struct RangeBin {
  std::string name;  // "0-10m", ...
  float lo_m, hi_m;  // [lo, hi)
};
// 0-10, 10-20, 20-30, 30+ m and the paper's 0-30 m table (supplement).
const std::vector<RangeBin>& range_bins();

// Scores of one frame (or one range bin of it). NaN where undefined: chamfer
// when either cloud is empty, occupancy when both are, MAE without pixels.
struct Scores {
  size_t pixels = 0;                    // pixels in the MAE
  size_t gt_points = 0, pred_points = 0;
  double mae_normalized, mae_m;         // mean |pred - gt|, in max_range units / metres
  double chamfer_sq_m2, chamfer_m;      // mean NN distance gt->pred + pred->gt: squared (paper's CD) / plain
  double iou, precision, recall, f1;    // 0.1 m voxel occupancy
  Scores();
};

// Metric names and values, in a fixed order (JSON keys, table columns).
std::vector<std::pair<std::string, double>> score_values(const Scores& s);

struct FrameMetrics {
  Scores all;
  std::vector<Scores> bins;  // parallel to range_bins()
};

// gt_norm, pred_norm: normalized high.rows x high.cols images (row-major);
// the low-res input is rows 0, f, 2f, ... of gt_norm. Non-finite values ->
// DataError. `voxel_m` is the occupancy voxel size.
FrameMetrics evaluate_frame(const float* gt_norm, const float* pred_norm, const SensorProfile& high, int factor,
                            Protocol protocol = Protocol::Official, bool mc = false, float voxel_m = 0.1f);

}  // namespace tulip
