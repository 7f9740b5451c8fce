// Plain structs the whole pipeline passes around.
#pragma once
#include <cmath>
#include <cstddef>
#include <limits>
#include <vector>

namespace tulip {

struct Point {
  float x = 0, y = 0, z = 0, intensity = 0;
};

// x, y and z all finite. Bitwise & on ints, no branch: loops over it vectorize.
__attribute__((always_inline)) inline bool finite_xyz(const Point& q) {
  constexpr float kMax = std::numeric_limits<float>::max();
  return (int(std::fabs(q.x) <= kMax) & int(std::fabs(q.y) <= kMax) & int(std::fabs(q.z) <= kMax)) != 0;
}

// Optional per-point channels are parallel to `points`: empty when the
// source had none, else exactly one entry per point.
struct PointCloud {
  std::vector<Point> points;
  bool has_intensity = true;  // false: files we write carry x y z only
  std::vector<int> ring;      // the sensor's beam index of each point (PCD/bin `ring`, captures)
  std::vector<float> time;    // per-point time in seconds from the file, when it has one
  size_t size() const { return points.size(); }
  bool has_ring() const { return !ring.empty(); }
  bool has_time() const { return !time.empty(); }
};

// DataError unless `ring` (the cloud's own ring field, or one found for it)
// has an entry for each point.
void check_ring_field(const PointCloud& cloud, const std::vector<int>& ring);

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
