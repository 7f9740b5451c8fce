// Rings from a ring-major storage order, and low-res scans placed by ring.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <set>

#include "lidar/rings.h"
#include "tests/lidar/lidar_test_util.h"

using namespace tulip;

namespace {

constexpr double kPi = 3.14159265358979323846;

// HDL-64E-like beams: non-uniform, 2 deg down to -24.8, denser at the top
// (so several beams share a row of the reference's uniform KITTI bins).
std::vector<double> hdl64_like() {
  std::vector<double> e;
  for (int i = 0; i < 32; ++i) e.push_back(2.0 - i / 3.0);
  for (int i = 0; i < 32; ++i) e.push_back(-8.83 - i * 0.5);
  return e;
}

struct RingMajorSpec {
  std::vector<double> elevation;  // per ring, in storage order
  int steps = 1800;               // azimuth steps per turn
  double seam = 0;                // azimuth (deg) where every ring starts
  double first_ring_from = 0;     // the first ring's returns start this far past the seam
  uint64_t seed = 1;
};

// A scan stored ring by ring as KITTI's .bin files: each ring one turn
// from the seam (azimuth growing), with a little jitter in azimuth and
// elevation, some dropped returns, and intensity = ring index.
PointCloud ring_major(const RingMajorSpec& s) {
  PointCloud c;
  uint64_t st = s.seed;
  auto uni = [&] {
    st = st * 6364136223846793005ull + 1442695040888963407ull;
    return double(st >> 11) / double(1ull << 53);
  };
  for (size_t k = 0; k < s.elevation.size(); ++k)
    for (int j = 0; j < s.steps; ++j) {
      const double along = 360.0 * j / s.steps;
      if ((k == 0 && along < s.first_ring_from) || uni() < 0.05) continue;
      const double az = (s.seam + along + (uni() - 0.5) * 0.04) * kPi / 180;
      const double el = (s.elevation[k] + (uni() - 0.5) * 0.02) * kPi / 180, r = 5 + 40 * uni();
      c.points.push_back({float(r * std::cos(el) * std::cos(az)), float(r * std::cos(el) * std::sin(az)),
                          float(r * std::sin(el)), float(k)});
    }
  return c;
}

// Every `step`-th ring of a ring-major cloud (by intensity = ring).
PointCloud every_nth_ring(const PointCloud& c, int step, int offset = 0) {
  PointCloud out;
  for (const Point& q : c.points)
    if (int(q.intensity) % step == offset) out.points.push_back(q);
  return out;
}

// Each of the 16 rings of `sub` (every 4th ring of `spec`'s scan) on the
// low-res row nearest its elevation, one ring a row.
void expect_rings_on_nearest_rows(const PointCloud& sub, const RingMajorSpec& spec) {
  const SensorProfile low = builtin_profile("kitti", 16);
  const LowResProjection lp = project_low_res(sub, low);
  EXPECT_EQ(lp.rings, 16);
  EXPECT_NE(lp.rows_from.find("ring order"), std::string::npos) << lp.rows_from;
  EXPECT_EQ(lp.stats.rows_from, RowSource::Ring);
  int filled_rows = 0;
  std::set<int> used;
  for (int r = 0; r < 16; ++r) {
    std::set<float> rings_in_row;
    size_t filled = 0;
    for (int u = 0; u < 1024; ++u)
      if (lp.image.at(r, u) > 0.f) rings_in_row.insert(lp.image.intensity[size_t(r) * 1024 + u]), ++filled;
    if (rings_in_row.empty()) continue;
    ASSERT_EQ(rings_in_row.size(), 1u) << "row " << r;
    const int k = int(*rings_in_row.begin());
    EXPECT_TRUE(used.insert(k).second) << "ring " << k << " on two rows";
    const double d = std::fabs(low.elevation_of_row(r) - spec.elevation[size_t(k)]);
    for (int other = 0; other < 16; ++other)
      EXPECT_LE(d, std::fabs(low.elevation_of_row(other) - spec.elevation[size_t(k)]) + 1e-6) << "ring " << k;
    EXPECT_GT(filled, 900u);
    ++filled_rows;
  }
  EXPECT_GE(filled_rows, 12);
}

}  // namespace

TEST(Rings, RecoveredFromARingMajorOrder) {
  RingMajorSpec spec;
  spec.elevation = hdl64_like();
  for (double seam : {0.0, -23.0, 80.0, 179.9})
    for (double first_from : {0.0, 25.0}) {
      spec.seam = seam;
      spec.first_ring_from = first_from;
      const PointCloud c = ring_major(spec);
      const RingOrder o = rings_from_order(c);
      ASSERT_TRUE(o.ring_major);
      EXPECT_EQ(o.rings, 64) << seam << " " << first_from;
      size_t wrong = 0;
      for (size_t i = 0; i < c.size(); ++i) wrong += o.ring[i] != int(c.points[i].intensity);
      EXPECT_EQ(wrong, 0u) << "seam " << seam << ", first ring from " << first_from;
      // Each ring's elevation, as ring_elevations gives it for the recovered rings.
      const std::vector<float> e = ring_elevations(c, o.ring);
      ASSERT_EQ(o.elevation.size(), e.size());
      for (size_t r = 0; r < e.size(); ++r) EXPECT_FLOAT_EQ(o.elevation[r], e[r]) << "ring " << r;
      EXPECT_NEAR(o.elevation.front(), spec.elevation.front(), 0.01);
      RingOrderOptions rings_only;
      rings_only.elevations = false;
      const RingOrder r = rings_from_order(c, rings_only);
      EXPECT_EQ(r.ring, o.ring);
      EXPECT_EQ(r.rings, o.rings);
      EXPECT_TRUE(r.elevation.empty());
      // The count alone (a full scan's case): the same rings, nothing per point.
      RingOrderOptions count_only;
      count_only.per_point = false;
      const RingOrder n = rings_from_order(c, count_only);
      EXPECT_EQ(n.rings, o.rings);
      EXPECT_TRUE(n.ring_major);
      EXPECT_TRUE(n.ring.empty());
      EXPECT_TRUE(n.elevation.empty());
    }
  // Not ring by ring, counted alone: still not ring-major.
  PointCloud shuffled = ring_major(spec);
  std::shuffle(shuffled.points.begin(), shuffled.points.end(), std::mt19937(5));
  RingOrderOptions count_only;
  count_only.per_point = false;
  EXPECT_FALSE(rings_from_order(shuffled, count_only).ring_major);
}

TEST(Rings, AzimuthJitterAtTheSeamStartsNoRing) {
  // Rings whose first points sit a little before the seam, and whose last
  // ones a little past it.
  RingMajorSpec spec;
  spec.elevation = {10, 5, 0, -5};
  PointCloud c = ring_major(spec);
  PointCloud j;
  for (size_t i = 0; i < c.size(); ++i) {
    j.points.push_back(c.points[i]);
    const bool ring_end = i + 1 == c.size() || c.points[i + 1].intensity != c.points[i].intensity;
    if (ring_end || i % 997 == 0) {  // a point 0.05 deg back across the seam, same ring
      Point q = c.points[i];
      const double r = std::hypot(q.x, q.y), az = std::atan2(q.y, q.x) - 0.05 * kPi / 180;
      q.x = float(r * std::cos(az)), q.y = float(r * std::sin(az));
      j.points.push_back(q);
    }
  }
  const RingOrder o = rings_from_order(j);
  EXPECT_EQ(o.rings, 4);
}

TEST(Rings, OtherOrdersAreNotRingMajor) {
  RingMajorSpec spec;
  spec.elevation = hdl64_like();
  const PointCloud rings = ring_major(spec);
  // Column by column (Ouster, Pandar files): one sweep.
  PointCloud columns;
  for (int j = 0; j < spec.steps; ++j)
    for (size_t k = 0; k < 64; ++k) {
      const size_t i = k * size_t(spec.steps) + size_t(j);
      if (i < rings.size()) columns.points.push_back(rings.points[i]);
    }
  EXPECT_FALSE(rings_from_order(columns).ring_major);
  // Shuffled.
  PointCloud shuffled = rings;
  std::shuffle(shuffled.points.begin(), shuffled.points.end(), std::mt19937(3));
  EXPECT_FALSE(rings_from_order(shuffled).ring_major);
  EXPECT_FALSE(rings_from_order(PointCloud{}).ring_major);
}

TEST(Rings, RowsNearestElevation) {
  const SensorProfile low = builtin_profile("kitti", 16);
  const float e5 = low.elevation_of_row(5), e9 = low.elevation_of_row(9);
  // Ring 1 has no returns; rings 2 and 3 both nearest row 9 (3 nearer); ring 4 above the grid.
  const std::vector<float> elev = {e5 + 0.1f, NAN, e9 - 0.3f, e9 + 0.05f, 30.f};
  EXPECT_EQ(rows_nearest_elevation(elev, low), (std::vector<int>{5, -1, -1, 9, -1}));
  PointCloud c;
  c.points = {{10, 0, 1, 0}, {10, 0, -1, 0}, {10, 0, 0, 0}, {0, 0, 0, 0}};
  const std::vector<float> e = ring_elevations(c, {0, 2, 0, 1});
  ASSERT_EQ(e.size(), 3u);
  EXPECT_NEAR(e[0], 5.7106f, 1e-3);  // median of 5.71 and 0: the upper one of two
  EXPECT_TRUE(std::isnan(e[1]));  // only a point at the origin
  EXPECT_NEAR(e[2], -5.7106f, 1e-3);
  EXPECT_THROW(ring_elevations(c, {0, 1}), DataError);
  EXPECT_THROW(ring_elevations(c, {0, -1, 0, 0}), DataError);
}

TEST(Rings, SixteenRingsOfAKittiScanGoToTheRowsNearestTheirElevations) {
  // Keeping every 4th ring of a real-like HDL-64E scan: its beams do not sit
  // on rows 0, 4, 8, ... of the reference's uniform bins; each ring goes on
  // the low-res row nearest its own elevation (within half a row spacing),
  // one ring a row: where the truth's rows 0, 4, 8, ... of that elevation are.
  // Twice as many points a ring as columns, and four times (more points than
  // a small scan has: dual returns, a finer azimuth step); the larger scan's
  // rings are first only counted, as a full scan's, then recovered in full.
  for (int steps : {1024 * 2, 1024 * 4}) {
    SCOPED_TRACE(steps);
    RingMajorSpec spec;
    spec.elevation = hdl64_like();
    spec.steps = steps;
    expect_rings_on_nearest_rows(every_nth_ring(ring_major(spec), 4), spec);
  }
}

TEST(Rings, ElevationBinsLeaveSixteenRingsOfAKittiScanScattered) {
  // Why rings are placed by their own elevation: the reference's uniform
  // bins of the 64-row grid scatter them and leave rows empty.
  RingMajorSpec spec;
  spec.elevation = hdl64_like();
  spec.steps = 1024 * 2;
  const PointCloud sub = every_nth_ring(ring_major(spec), 4);
  const SensorProfile low = builtin_profile("kitti", 16);
  size_t empty_rows = 0;  // the old way: bins of the 64-row grid
  const RangeImage binned = project(sub, low);
  for (int r = 0; r < 16; ++r) {
    size_t n = 0;
    for (int u = 0; u < 1024; ++u) n += binned.at(r, u) > 0.f;
    empty_rows += n < 100;
  }
  EXPECT_GE(empty_rows, 4u);
}

TEST(Rings, LowResPlacementRefusesWhatItCannotPlace) {
  RingMajorSpec spec;
  spec.elevation = hdl64_like();
  const PointCloud full = ring_major(spec);
  const SensorProfile low = builtin_profile("kitti", 16);
  // A full scan keeps the reference's rows 0, 4, 8, ... of its bins.
  const LowResProjection f = project_low_res(full, low);
  EXPECT_EQ(f.rings, 64);
  EXPECT_NE(f.rows_from.find("full scan of 64 rings"), std::string::npos) << f.rows_from;
  EXPECT_EQ(f.image.range, project(full, low).range);
  // 32 rings: neither one per low-res row nor a full scan.
  tulip::testing::expect_error([&] { project_low_res(every_nth_ring(full, 2), low); }, "32 rings",
                               "places 16 (one per low-res row: rows 0, 4, ..., 60 of 64) or a full scan of 64");
  // Not ring by ring: the profile's bins, as before.
  PointCloud shuffled = full;
  std::shuffle(shuffled.points.begin(), shuffled.points.end(), std::mt19937(3));
  const LowResProjection s = project_low_res(shuffled, low);
  EXPECT_EQ(s.rings, 0);
  EXPECT_NE(s.rows_from.find("not stored ring by ring"), std::string::npos);
}

TEST(Rings, RingFieldScansPlaceTheirRingsByElevation) {
  // A 16-beam scan with its ring field (a VLP-16's, ring 0 lowest) for the
  // kitti model; its own numbering does not matter.
  const SensorProfile low = builtin_profile("kitti", 16);
  PointCloud c;
  for (int ring = 0; ring < 16; ++ring)
    for (int j = 0; j < 1024; ++j) {
      const double az = (j + 0.5) * 2 * kPi / 1024, el = (-15.0 + 2.0 * ring) * kPi / 180;
      c.points.push_back({float(20 * std::cos(el) * std::cos(az)), float(20 * std::cos(el) * std::sin(az)),
                          float(20 * std::sin(el)), float(ring)});
      c.ring.push_back(100 + 3 * ring);  // any numbering
    }
  const LowResProjection lp = project_low_res(c, low);
  EXPECT_NE(lp.rows_from.find("ring field"), std::string::npos);
  // Its rings within kitti's rows go on the rows nearest their elevations;
  // the ones above the grid (the VLP-16 looks up to +15 deg) have no row.
  int filled_rows = 0;
  for (int r = 0; r < 16; ++r) {
    const float ring = lp.image.intensity[size_t(r) * 1024 + 5];
    if (!(lp.image.at(r, 5) > 0.f)) continue;
    for (int u = 0; u < 1024; u += 97) EXPECT_EQ(lp.image.intensity[size_t(r) * 1024 + u], ring) << r << "," << u;
    const double el = -15.0 + 2.0 * ring;
    EXPECT_LE(std::fabs(low.elevation_of_row(r) - el), 0.5 * std::fabs(low.elevation_of_row(1) - low.elevation_of_row(0)) + 1e-6);
    ++filled_rows;
  }
  EXPECT_GE(filled_rows, 8);
  EXPECT_LT(filled_rows, 16);
  // A pandar64 scan of the 16 rings its own low-res grid is made of (full
  // rows 0, 4, 8, ...; row 0 top = ring 63), original numbers: each on its row.
  const SensorProfile plow = builtin_profile("pandar64", 16);
  PointCloud p;
  const SensorProfile pfull = builtin_profile("pandar64");
  for (int ring = 63; ring >= 0; ring -= 4)
    for (int j = 0; j < 1800; ++j) {
      const double az = j * 2 * kPi / 1800, el = pfull.elevation_of_full_row(pfull.full_row_of_ring(ring)) * kPi / 180;
      p.points.push_back({float(30 * std::cos(el) * std::cos(az)), float(30 * std::cos(el) * std::sin(az)),
                          float(30 * std::sin(el)), float(ring)});
      p.ring.push_back(ring);
    }
  const LowResProjection pp = project_low_res(p, plow);
  EXPECT_EQ(pp.rings, 16);
  for (int r = 0; r < 16; ++r) EXPECT_EQ(pp.image.intensity[size_t(r) * 1800 + 5], float(63 - 4 * r)) << r;
}
