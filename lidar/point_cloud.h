// Plain structs the whole pipeline passes around.
#pragma once
#include <cstddef>
#include <vector>

namespace tulip {

struct Point {
  float x = 0, y = 0, z = 0, intensity = 0;
};

struct PointCloud {
  std::vector<Point> points;
  bool has_intensity = true;  // false: files we write carry x y z only
  size_t size() const { return points.size(); }
};

// Row-major rows x cols image, two channels. range in metres, 0 = no return.
struct RangeImage {
  int rows = 0, cols = 0;
  std::vector<float> range;
  std::vector<float> intensity;

  RangeImage() = default;
  RangeImage(int r, int c) : rows(r), cols(c), range(size_t(r) * c, 0.f), intensity(size_t(r) * c, 0.f) {}
  size_t size() const { return size_t(rows) * cols; }
  float& at(int r, int c) { return range[size_t(r) * cols + c]; }
  float at(int r, int c) const { return range[size_t(r) * cols + c]; }
};

}  // namespace tulip
