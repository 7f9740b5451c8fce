// Nearest-neighbour distances between point clouds (KD-tree, nanoflann).
#pragma once
#include <cstddef>
#include <vector>

namespace tulip {

// For each of the `nq` query points (xyz triplets), the squared distance
// (float32, as the reference) to the closest of the `nr` reference points.
// `nr` must be > 0. Identical reference points are merged first: clouds from
// range images hold thousands of copies of the origin, which would otherwise
// make every query near it visit all of them.
std::vector<float> nearest_sq_dist(const float* query, size_t nq, const float* ref, size_t nr);

// The same by exhaustive search: the test oracle.
std::vector<float> nearest_sq_dist_brute(const float* query, size_t nq, const float* ref, size_t nr);

struct Chamfer {
  double sq_m2 = 0;  // mean sq. distance gt->pred + mean pred->gt (the paper's CD)
  double m = 0;      // the same with plain distances
};

// Both clouds non-empty.
Chamfer chamfer(const float* gt, size_t ng, const float* pred, size_t np);

}  // namespace tulip
