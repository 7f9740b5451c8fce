// A synthetic normalized range image for the report tests.
#pragma once
#include <vector>

#include "lidar/profile.h"

namespace tulip::testing {

// Returns everywhere but every `gap`-th column; ranges grow with row and column, offset by `shift` metres.
inline std::vector<float> scene(const tulip::SensorProfile& p, float shift, int gap = 7) {
  std::vector<float> img(size_t(p.rows) * p.cols);
  for (int r = 0; r < p.rows; ++r)
    for (int c = 0; c < p.cols; ++c)
      img[size_t(r) * p.cols + c] = c % gap == 0 ? 0.f : (6.f + 0.5f * float(r) + shift + float(c % 40)) / p.max_range;
  return img;
}

}  // namespace tulip::testing
