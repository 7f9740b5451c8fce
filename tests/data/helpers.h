// Dataset images for the data tests (scratch folders: tests/support).
#pragma once
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "lidar/npy.h"
#include "tests/support/scratch.h"

namespace tulip::testing {

namespace fs = std::filesystem;

// Writes rows x cols (x 2 when `intensity`) float32 .npy with range value(r, c)
// and intensity -1, creating the folders.
inline void write_image(const fs::path& p, int rows, int cols, const std::function<float(int, int)>& value,
                        bool intensity = true) {
  fs::create_directories(p.parent_path());
  const size_t ch = intensity ? 2 : 1;
  std::vector<float> v(size_t(rows) * cols * ch);
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < cols; ++c) {
      v[(size_t(r) * cols + c) * ch] = value(r, c);
      if (intensity) v[(size_t(r) * cols + c) * ch + 1] = -1.f;
    }
  std::vector<size_t> shape = {size_t(rows), size_t(cols)};
  if (intensity) shape.push_back(2);
  tulip::write_npy(p.string(), v.data(), shape);
}

// A distinct range per (frame, row, col), inside every profile's valid interval.
inline float pattern(int frame, int r, int c) { return 3.f + 0.5f * frame + 0.25f * r + 0.001f * c; }

}  // namespace tulip::testing
