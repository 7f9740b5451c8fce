#include "eval/frame_io.h"

#include <cmath>

#include "lidar/npy.h"
#include "util/error.h"

namespace tulip {

namespace {
std::string shape_text(const std::vector<size_t>& shape) {
  std::string s = "(";
  for (size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
  return s + ")";
}
}  // namespace

NormImage read_norm_image(const std::string& path) {
  NpyArray a = read_npy(path);
  const auto& sh = a.shape;
  bool ok = sh.size() >= 2 && sh[sh.size() - 2] > 0 && sh[sh.size() - 1] > 0;
  for (size_t i = 0; ok && i + 2 < sh.size(); ++i) ok = sh[i] == 1;
  if (!ok) throw file_error(path, "expected one H x W range image, got shape " + shape_text(sh));
  NormImage img;
  img.rows = int(sh[sh.size() - 2]);
  img.cols = int(sh[sh.size() - 1]);
  img.data = std::move(a.data);
  for (size_t i = 0; i < img.data.size(); ++i)
    if (!std::isfinite(img.data[i]))
      throw file_error(path, "non-finite value at row " + std::to_string(i / img.cols) + ", column " +
                                 std::to_string(i % img.cols));
  return img;
}

}  // namespace tulip
