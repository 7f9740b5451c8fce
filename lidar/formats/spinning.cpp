// What spinning sensors' decoders share.
#include "lidar/formats/spinning.h"

#include <numeric>

#include "lidar/fast_angles.h"
#include "util/error.h"

namespace tulip {

Echo echo_from_name(const std::string& name, const std::string& option) {
  if (name == "strongest") return Echo::Strongest;
  if (name == "last") return Echo::Last;
  throw UsageError(option + " must be strongest or last, not '" + name + "'");
}

std::vector<int> rings_by_elevation(const std::vector<double>& elev) {
  std::vector<int> order(elev.size()), ring(elev.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return elev[size_t(a)] < elev[size_t(b)]; });
  for (size_t r = 0; r < order.size(); ++r) ring[size_t(order[r])] = int(r);
  return ring;
}

// A hair of tolerance in the column: azimuths on a bin edge (common, steps
// divide 360) all fall forward.
void place_in_image(RangeImage& image, int ring, double az, float dist, float refl) {
  const int cols = image.cols;
  const int col = std::min(cols - 1, int(mod360(az + 180.0) / 360.0 * cols + 1e-6));
  const size_t at = size_t(image.rows - 1 - ring) * size_t(cols) + size_t(col);
  float& r = image.range[at];
  if (r == 0 || dist < r) r = dist, image.intensity[at] = refl;
}

}  // namespace tulip
