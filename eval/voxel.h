// Voxel occupancy agreement of two clouds (docs/reference.md, Evaluation protocol; after Kwon et al. ILN).
#pragma once
#include <cstddef>

namespace tulip {

struct Occupancy {
  size_t gt_voxels = 0, pred_voxels = 0, common = 0;
  double iou = 0, precision = 0, recall = 0, f1 = 0;
};

// Voxels of `voxel` metres over the joint bounding box of both clouds (xyz
// triplets); a voxel is occupied when it holds a point. Index =
// trunc((p - min) / voxel) computed in float32, as the reference: done in
// float64 the counts move. IoU = |P∩G| / |P∪G|, precision = |P∩G| / |P|,
// recall = |P∩G| / |G|; a ratio with an empty denominator is 0.
Occupancy occupancy(const float* gt, size_t ng, const float* pred, size_t np, float voxel = 0.1f);

}  // namespace tulip
