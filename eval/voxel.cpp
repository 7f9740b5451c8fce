#include "eval/voxel.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "util/error.h"

namespace tulip {

namespace {

constexpr int kBits = 21;  // per axis: 2^21 voxels of 0.1 m = 209 km

std::vector<uint64_t> voxel_keys(const float* p, size_t n, const float lo[3], float voxel) {
  std::vector<uint64_t> keys(n);
  for (size_t i = 0; i < n; ++i) {
    uint64_t key = 0;
    for (int d = 0; d < 3; ++d) {
      const float offset = p[3 * i + d] - lo[d];  // float32, then trunc, as the reference
      const auto idx = static_cast<int64_t>(offset / voxel);
      if (idx >= (int64_t(1) << kBits))
        throw DataError("voxel occupancy: cloud extent too large for " + std::to_string(voxel) + " m voxels");
      key = (key << kBits) | uint64_t(idx);
    }
    keys[i] = key;
  }
  std::sort(keys.begin(), keys.end());
  keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
  return keys;
}

double ratio(size_t a, size_t b) { return b == 0 ? 0.0 : double(a) / double(b); }

}  // namespace

Occupancy occupancy(const float* gt, size_t ng, const float* pred, size_t np, float voxel) {
  if (!(voxel > 0)) throw UsageError("voxel occupancy: voxel size must be positive");
  float lo[3] = {INFINITY, INFINITY, INFINITY};
  for (const auto& [p, n] : {std::make_pair(gt, ng), std::make_pair(pred, np)})
    for (size_t i = 0; i < n; ++i)
      for (int d = 0; d < 3; ++d) {
        if (!std::isfinite(p[3 * i + d])) throw DataError("voxel occupancy: non-finite coordinate");
        lo[d] = std::min(lo[d], p[3 * i + d]);
      }
  const std::vector<uint64_t> g = voxel_keys(gt, ng, lo, voxel), q = voxel_keys(pred, np, lo, voxel);
  Occupancy o;
  o.gt_voxels = g.size();
  o.pred_voxels = q.size();
  std::vector<uint64_t> both;
  std::set_intersection(g.begin(), g.end(), q.begin(), q.end(), std::back_inserter(both));
  o.common = both.size();
  o.iou = ratio(o.common, o.gt_voxels + o.pred_voxels - o.common);
  o.precision = ratio(o.common, o.pred_voxels);
  o.recall = ratio(o.common, o.gt_voxels);
  o.f1 = o.precision + o.recall > 0 ? 2 * o.precision * o.recall / (o.precision + o.recall) : 0.0;
  return o;
}

}  // namespace tulip
