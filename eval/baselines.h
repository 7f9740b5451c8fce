// Classical upsampling baselines between the kept rows (the baseline rows of the evaluation tables).
#pragma once
#include <string>
#include <vector>

namespace tulip {

enum class Interp { Nearest, Bilinear, Bicubic };
Interp interp_from_name(const std::string& name);  // "nearest" | "bilinear" | "bicubic"; UsageError otherwise

// `low` is low_rows x cols (row-major) holding rows 0, f, 2f, ... of the
// high-res image; returns (low_rows*factor) x cols. Bilinear = linear
// interpolation between kept rows along the vertical axis (columns are
// already at full resolution); rows past the last kept one repeat it.
std::vector<float> upsample_rows(const std::vector<float>& low, int low_rows, int cols, int factor, Interp method);

}  // namespace tulip
