// The one projection routine of tulip: scans <-> range images.
// Dataset building, evaluation, simulation and upsampling all call these.
#pragma once
#include <cstddef>
#include <optional>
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
  RowSource rows_from = RowSource::Elevation;  // where the rows came from
};

struct ProjectOptions {
  // Where rows come from; unset: the profile's row_source (an Ouster profile
  // takes a whole staggered frame without ring field by point order).
  std::optional<RowSource> row_source;
  // Rows from the ring field: the image row of each ring value (index = ring,
  // -1 = not kept), for a cloud numbered otherwise than the profile's sensor
  // (a ring-subsampled scan); empty: the profile's ring order
  // (SensorProfile::full_row_of_ring, rows off this grid dropped).
  std::vector<int> ring_rows;
};

// Points -> range image of `profile`. Rows by elevation: kitti the
// reference's raw-.bin rule, carla / tables the nearest beam. Rows by ring:
// the point's ring field (DataError when the cloud has none or a ring is out
// of range). Rows by point order: an Ouster frame of exactly rows*cols (or
// full_rows*cols) points in the staggered order (durlar). Columns come from
// azimuth with the profile's own rule, whatever the row source.
RangeImage project(const PointCloud& cloud, const SensorProfile& profile, const ProjectOptions& options,
                   ProjectStats* stats = nullptr);
RangeImage project(const PointCloud& cloud, const SensorProfile& profile, ProjectStats* stats = nullptr);

// numpy's float32 arctan2 as the reference's dataset was built with it: the
// AVX-512 (SVML) kernel numpy dispatches to, which can differ from a
// correctly rounded atan2f by a few ulp and so moves points across bin edges.
float reference_atan2f(float y, float x);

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
