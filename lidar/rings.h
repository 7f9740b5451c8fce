// A scan's rings (the sensor's beams): recovered from the storage order of a
// ring-major file, ordered by elevation, and placed on a low-res grid.
#pragma once
#include <string>
#include <vector>

#include "lidar/point_cloud.h"
#include "lidar/profile.h"
#include "lidar/projection.h"

namespace tulip {

struct RingOrderOptions {
  // A ring ends where the azimuth, counted from the seam in the direction of
  // rotation, jumps back by more than this (degrees). Smaller backward steps
  // are jitter.
  double min_jump_deg = 180;
  // Orders with fewer points per ring, or more rings than a sensor has, are
  // taken as not ring by ring (columns, shuffled points).
  double min_points_per_ring = 64;
  int max_rings = 512;
  // RingOrder::elevation: a median per ring; a caller that needs only the
  // rings leaves it empty.
  bool elevations = true;
  // false: only RingOrder::rings and ring_major (`ring` and `elevation` left
  // empty), from the seams alone, without the boundary refinement (which
  // moves boundaries but never adds or removes a ring): a full scan's count
  // of rings at a fraction of the cost.
  bool per_point = true;
};

struct RingOrder {
  std::vector<int> ring;    // per point: 0 = the first ring in storage order (empty if not asked)
  std::vector<float> elevation;  // per ring: median elevation (degrees) of its returns (empty if not asked)
  int rings = 0;
  bool ring_major = false;  // the order looked ring by ring (else `ring` is meaningless)
};

// Rings of a cloud stored ring by ring, each ring one sweep in azimuth (KITTI
// .bin files): a new ring starts where the azimuth jumps back across the
// seam (where the file's first ring starts and its last one ends). Each ring
// boundary is then moved within the seam's neighbourhood to where the
// elevation changes from one ring's to the next's, so an uncertain seam does
// not move points between rings. Points at the origin or not finite take the
// ring of the point before them. Every ring found has a return.
RingOrder rings_from_order(const PointCloud& cloud, const RingOrderOptions& opt = {});

// Median elevation (degrees, from the origin) of each ring value's returns;
// index = ring value, NaN where a ring value has none.
std::vector<float> ring_elevations(const PointCloud& cloud, const std::vector<int>& ring);

// The row of `low` for each ring (index = ring value): the row nearest the
// ring's elevation, when within half a row spacing of it; a row two rings
// would share keeps the nearer; -1 for the others and for NaN elevations.
std::vector<int> rows_nearest_elevation(const std::vector<float>& ring_elevation, const SensorProfile& low);

struct LowResProjection {
  RangeImage image;
  ProjectStats stats;
  int rings = 0;          // distinct rings found (0: no ring information)
  std::string rows_from;  // how rows were placed, for logs
};

// A scan -> the low-res grid `low` (rows 0, f, 2f, ... of its full grid),
// with the rings of the scan's own sensor: from its ring field, else from a
// ring-major storage order. A scan of low.rows rings puts each on the row
// nearest its elevation, when within half a row spacing (a row two rings
// would share keeps the nearer; rows without a ring stay empty, as the
// truth's rows 0, f, 2f, ... are where a sensor has no beam); a full scan (low.full_rows rings, or at least 7/8 of them
// when some beams saw nothing) keeps rows 0, f, 2f, ... of the full grid (by
// ring field for ring profiles, else by elevation, as the reference derives
// low-res inputs); other ring counts are a DataError. A
// scan without ring information is binned by the profile (elevation; an
// Ouster profile's whole frame by point order).
LowResProjection project_low_res(const PointCloud& scan, const SensorProfile& low);

}  // namespace tulip
