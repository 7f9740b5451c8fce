// From a network's prediction to what a user gets: the valid interval, the
// measured rows put back, the point of each pixel and the cloud of the
// returned pixels. One place for the upsampler, the metrics and the report,
// so the cloud a user gets is the one the metrics score.
#pragma once
#include <cstddef>
#include <vector>

#include "lidar/point_cloud.h"
#include "lidar/profile.h"

namespace tulip {

// Predictions outside the valid interval -> 0: the profile's [valid_min,
// valid_max], except kitti after MC dropout, which keeps [0, 1] (docs/reference.md, Evaluation protocol).
std::vector<float> clip_prediction(const float* pred_norm, const SensorProfile& high, bool mc);

// Rows 0, f, 2f, ... of `pred` (high.rows x high.cols) replaced by the same
// rows of the full-resolution `input_high`. UsageError unless f divides the rows.
void restore_input_rows(std::vector<float>& pred, const float* input_high, const SensorProfile& high, int factor);
// The same from the low-res image itself: its row r goes to row r * f.
void restore_low_rows(std::vector<float>& pred, const float* low, const SensorProfile& high, int factor);

// Both steps: the prediction as the metrics see it (and as reports show it).
std::vector<float> prepare_prediction(const float* gt_norm, const float* pred_norm, const SensorProfile& high,
                                      int factor, bool mc);

// Index in unproject_normalized()'s output of pixel (row, col): the pixel
// index, except for the Ouster model, whose points come out destaggered (docs/reference.md, Projections).
size_t point_index(const SensorProfile& profile, int row, int col);

// The points of the pixels with a return (range > 0), in pixel order, with intensity.
PointCloud returned_points(const RangeImage& image, const SensorProfile& profile);

}  // namespace tulip
