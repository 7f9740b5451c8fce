#include "lidar/prediction.h"

#include <algorithm>
#include <string>

#include "lidar/projection.h"
#include "util/error.h"

namespace tulip {
namespace {

// Rows 0, f, 2f, ... of `pred` from `rows`, whose row k * step is output row k * f.
void restore_rows(std::vector<float>& pred, const float* rows, int step, const SensorProfile& high, int factor) {
  if (factor < 1 || high.rows % factor != 0)
    throw UsageError("downsample factor " + std::to_string(factor) + " does not divide " +
                     std::to_string(high.rows) + " rows");
  const size_t w = size_t(high.cols);
  for (int r = 0, k = 0; r < high.rows; r += factor, ++k)
    std::copy(rows + size_t(k) * step * w, rows + (size_t(k) * step + 1) * w, pred.begin() + r * w);
}

}  // namespace

std::vector<float> clip_prediction(const float* pred_norm, const SensorProfile& high, bool mc) {
  const float lo = (mc && high.model == BeamModel::Kitti) ? 0.f : high.valid_min, hi = high.valid_max;
  std::vector<float> out(pred_norm, pred_norm + high.rows * size_t(high.cols));
  for (float& v : out)
    if (v < lo || v > hi) v = 0.f;
  return out;
}

void restore_input_rows(std::vector<float>& pred, const float* input_high, const SensorProfile& high, int factor) {
  restore_rows(pred, input_high, factor, high, factor);
}

void restore_low_rows(std::vector<float>& pred, const float* low, const SensorProfile& high, int factor) {
  restore_rows(pred, low, 1, high, factor);
}

std::vector<float> prepare_prediction(const float* gt_norm, const float* pred_norm, const SensorProfile& high,
                                      int factor, bool mc) {
  std::vector<float> pred = clip_prediction(pred_norm, high, mc);
  restore_input_rows(pred, gt_norm, high, factor);
  return pred;
}

size_t point_index(const SensorProfile& p, int row, int col) {
  if (p.model != BeamModel::Ouster) return size_t(row) * p.cols + col;
  const int shift = p.shift_of_row(row);
  return size_t(row) * p.cols + size_t(((col + p.cols - shift) % p.cols + p.cols) % p.cols);
}

PointCloud returned_points(const RangeImage& image, const SensorProfile& profile) {
  const PointCloud all = unproject(image, profile);  // a point for every pixel
  PointCloud cloud;
  cloud.has_intensity = true;
  cloud.points.reserve(size_t(std::count_if(image.range.begin(), image.range.end(), [](float r) { return r > 0.f; })));
  for (int row = 0; row < profile.rows; ++row)
    for (int c = 0; c < profile.cols; ++c)
      if (image.at(row, c) > 0.f) cloud.points.push_back(all.points[point_index(profile, row, c)]);
  return cloud;
}

}  // namespace tulip
