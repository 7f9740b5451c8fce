// The one projection routine of tulip: scans <-> range images (SPEC §1).
// Dataset building, evaluation, simulation and upsampling all call these.
#pragma once
#include <cstddef>
#include <vector>

#include "lidar/point_cloud.h"
#include "lidar/profile.h"

namespace tulip {

struct ProjectStats {
  size_t input = 0;         // points given
  size_t projected = 0;     // points that landed in a pixel
  size_t out_of_view = 0;   // outside the rows/cols
  size_t non_finite = 0;    // NaN/Inf coordinates, skipped
  size_t overwritten = 0;   // pixels written more than once (later point wins)
};

// Points -> range image of `profile` (kitti: the reference's raw-.bin rule;
// durlar: Ouster staggered order, needs exactly rows*cols points; carla /
// custom: nearest beam by elevation + azimuth column).
RangeImage project(const PointCloud& cloud, const SensorProfile& profile, ProjectStats* stats = nullptr);

// Range image (metres) -> one point per pixel, zeros included (they sit at
// the origin), in the reference's order. Float32 arithmetic as the reference.
PointCloud unproject(const RangeImage& image, const SensorProfile& profile);

// Same on a normalized range image (values in units of max_range), the form
// the network and the metrics use; returns xyz triplets, rows*cols*3 floats.
std::vector<float> unproject_normalized(const float* image, const SensorProfile& profile);

// The ray of pixel (row, col): a return at range r lies at
// origin + (r - range_offset) * direction (|direction| = 1). Used by the simulator.
struct BeamRay {
  float origin[3];
  float direction[3];
  float range_offset;
};
BeamRay beam_ray(const SensorProfile& profile, int row, int col);

}  // namespace tulip
