// Loading the normalized range images the metrics compare.
#pragma once
#include <string>
#include <vector>

namespace tulip {

struct NormImage {
  int rows = 0, cols = 0;
  std::vector<float> data;  // row-major, range / max_range
};

// A .npy holding one H x W image (leading singleton axes, as 1 x 1 x H x W,
// are accepted). DataError naming the file: unreadable, other shape, or a
// non-finite value (with its row and column).
NormImage read_norm_image(const std::string& path);

}  // namespace tulip
