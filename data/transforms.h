// The reference's per-sample transforms, on single-channel row-major images.
//
// What the reference does per profile (docs/reference.md, Profiles; input and target get the same
// chain, the input then keeps rows 0, f, 2f, ...):
//   kitti:  r / 80, no filter (values as stored), log1p
//   durlar: r / 120, values outside [0.3/120, 1] -> 0, log1p
//   carla:  r / 80,  values outside [2/80, 1] -> 0, log1p
//   custom: r / max_range, values outside [valid_min, valid_max] -> 0, log1p
// Row subsampling commutes with these element-wise steps, so its place in the
// chain does not matter. Augmentation (training only): a circular horizontal
// roll and/or a width crop, with one shift/window per sample shared by input
// and target. (The reference draws its roll once per run; here it is drawn
// per sample from (seed, epoch, index), which is reproducible and richer.)
#pragma once
#include <cstdint>
#include <cstddef>
#include <vector>

#include "lidar/profile.h"

namespace tulip {

// Single-channel row-major image.
struct Image {
  int rows = 0, cols = 0;
  std::vector<float> data;

  Image() = default;
  Image(int r, int c) : rows(r), cols(c), data(size_t(r) * c, 0.f) {}
  size_t size() const { return size_t(rows) * cols; }
  float at(int r, int c) const { return data[size_t(r) * cols + c]; }
};

struct Transform {
  float max_range = 80.f;  // normalization divisor (m)
  bool filter = false;     // zero normalized values outside [keep_min, keep_max]
  float keep_min = 0.f, keep_max = 1.f;
  int factor = 4;          // input = rows 0, f, 2f, ... of the target
  bool log = true;         // network space = log1p(normalized)
  bool roll = false;       // random circular horizontal shift (training)
  int crop_width = 0;      // >0: keep this many columns (random in training, centred otherwise)
};

// f of `--low h w --high H W`: H / h; UsageError unless w == W and h divides H
// (only the vertical resolution grows).
int upsampling_factor(int low_rows, int low_cols, int high_rows, int high_cols);

// UsageError unless factor >= 1 divides rows.
void check_factor(int rows, int factor);

// The reference's chain for a (high-res) profile, see the table above.
Transform reference_transform(const SensorProfile& profile, int factor, bool log = true);

// Metres -> normalized (and filtered when the transform says so), in place.
void normalize(Image& image, const Transform& t);
// Normalized -> network space (log1p when t.log), in place.
void to_network(Image& image, const Transform& t);
// Rows 0, f, 2f, ... (rows must be a multiple of f).
Image keep_rows(const Image& image, int factor);

// Where a sample's columns come from: out(r, j) = in(r, (offset + j - shift) mod W)
// for j < width, i.e. torch.roll(x, shift, -1) followed by a crop at `offset`.
struct Window {
  int shift = 0;
  int offset = 0;
  int width = 0;  // 0 = full width
};
Image apply_window(const Image& image, const Window& w);

// Training window of sample `index` in `epoch`: roll shift uniform in [0, W)
// when t.roll, crop offset uniform in [0, W - crop] when cropping.
Window train_window(const Transform& t, int cols, uint64_t seed, uint64_t epoch, size_t index);
// Evaluation window: no roll, centred crop ((W - crop) / 2) when cropping.
Window eval_window(const Transform& t, int cols);

}  // namespace tulip
