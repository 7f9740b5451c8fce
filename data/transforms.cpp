#include "data/transforms.h"

#include <cmath>
#include <string>

#include "data/random.h"
#include "util/error.h"

namespace tulip {

int upsampling_factor(int low_rows, int low_cols, int high_rows, int high_cols) {
  auto shape = [](int r, int c) { return std::to_string(r) + " x " + std::to_string(c); };
  if (low_rows < 1 || low_cols < 1 || low_cols != high_cols || high_rows % low_rows != 0)
    throw UsageError("cannot upsample " + shape(low_rows, low_cols) + " to " + shape(high_rows, high_cols) +
                     ": the widths must match and the low-res rows must divide the high-res rows");
  return high_rows / low_rows;
}

void check_factor(int rows, int factor) {
  if (factor < 1 || rows % factor != 0)
    throw UsageError("upsampling factor " + std::to_string(factor) + " does not divide the " + std::to_string(rows) + " rows");
}

Transform reference_transform(const SensorProfile& profile, int factor, bool log) {
  check_factor(profile.rows, factor);
  Transform t;
  t.max_range = profile.max_range;
  t.factor = factor;
  t.log = log;
  // KITTI: the reference scales only; its valid interval applies to predictions.
  t.filter = profile.model != BeamModel::Kitti;
  t.keep_min = profile.valid_min;
  t.keep_max = profile.valid_max;
  return t;
}

void normalize(Image& image, const Transform& t) {
  const float scale = 1.f / t.max_range;  // the reference multiplies by 1/max_range
  for (float& v : image.data) {
    v *= scale;
    if (t.filter && !(v >= t.keep_min && v <= t.keep_max)) v = 0.f;
  }
}

void to_network(Image& image, const Transform& t) {
  if (!t.log) return;
  for (float& v : image.data) v = std::log1p(v);
}

Image keep_rows(const Image& image, int factor) {
  check_factor(image.rows, factor);
  Image out(image.rows / factor, image.cols);
  for (int r = 0; r < out.rows; ++r)
    for (int c = 0; c < image.cols; ++c) out.data[size_t(r) * out.cols + c] = image.at(r * factor, c);
  return out;
}

Image apply_window(const Image& image, const Window& w) {
  const int W = image.cols;
  const int width = w.width > 0 ? w.width : W;
  if (width > W) throw UsageError("crop width " + std::to_string(width) + " exceeds image width " + std::to_string(W));
  Image out(image.rows, width);
  for (int r = 0; r < image.rows; ++r)
    for (int j = 0; j < width; ++j) {
      int src = ((w.offset + j - w.shift) % W + W) % W;
      out.data[size_t(r) * width + j] = image.at(r, src);
    }
  return out;
}

Window train_window(const Transform& t, int cols, uint64_t seed, uint64_t epoch, size_t index) {
  Window w;
  w.width = t.crop_width;
  if (t.roll) w.shift = int(below(hash_key(seed, epoch, index, 1), uint64_t(cols)));
  if (t.crop_width > 0 && t.crop_width < cols)
    w.offset = int(below(hash_key(seed, epoch, index, 2), uint64_t(cols - t.crop_width + 1)));
  return w;
}

Window eval_window(const Transform& t, int cols) {
  Window w;
  w.width = t.crop_width;
  if (t.crop_width > 0 && t.crop_width < cols) w.offset = (cols - t.crop_width) / 2;
  return w;
}

}  // namespace tulip
