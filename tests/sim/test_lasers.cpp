// The laser sensor: the HDL-64E table, the fits it was measured with (on
// synthetic clouds whose answers are known), and what firing it adds to a scan.
#include <gtest/gtest.h>

#include <cmath>

#include "sim/lasers.h"
#include "sim/raycast.h"
#include "sim/rng.h"
#include "sim/simulate.h"

using namespace tulip;

namespace {

constexpr float kDeg = 3.14159265f / 180.f;

// A ring of `n` points per laser, turning counter-clockwise from azimuth
// `start` to 360 - `start` deg, on cones z = z_offset + tan(elevation) * xy,
// xy in [5, 40); intensity uniform in [0.2, 0.6).
PointCloud cones(const std::vector<Laser>& lasers, int n, float start = 0.5f, uint64_t seed = 1) {
  PointCloud c;
  Rng rng(seed);
  for (const Laser& l : lasers)
    for (int j = 0; j < n; ++j) {
      const float az = (start + (360.f - 2.f * start) * j / n) * kDeg, xy = rng.uniform(5.f, 40.f);
      c.points.push_back({xy * std::cos(az), xy * std::sin(az),
                          l.z_offset_m + xy * std::tan(l.elevation_deg * kDeg), rng.uniform(0.2f, 0.6f)});
    }
  return c;
}

// A wall 20 m ahead and a box 3.5 m before it: depth edges the sensor mixes.
Scene edge_scene() {
  Scene s;
  s.prims.push_back(make_box(20.5f, 0.f, 5.f, 0.5f, 30.f, 5.f, 0.f, Material::Wall));
  s.prims.push_back(make_box(17.f, 3.f, 5.f, 0.5f, 1.f, 5.f, 0.f, Material::Wall));
  build_grid(s);
  s.sensor.z = 1.73f;
  return s;
}

}  // namespace

TEST(SimLasers, Hdl64eTableIsTwoBlocksOfThirtyTwo) {
  const LaserSensor s = hdl64e_kitti();
  ASSERT_EQ(s.lasers.size(), 64u);
  EXPECT_EQ(s.firings, 2000);
  for (size_t k = 1; k < 64; ++k) EXPECT_LT(s.lasers[k].elevation_deg, s.lasers[k - 1].elevation_deg) << k;
  EXPECT_NEAR(s.lasers[0].elevation_deg, 2.f, 0.2f);
  EXPECT_NEAR(s.lasers[63].elevation_deg, -25.f, 0.2f);
  for (size_t k = 0; k < 64; ++k) EXPECT_NEAR(s.lasers[k].z_offset_m, k < 32 ? 0.20f : 0.12f, 0.015f) << k;
  EXPECT_TRUE(s.is_blocked(63, 179.f));   // the car's rear
  EXPECT_TRUE(s.is_blocked(63, 0.f));     // its bonnet
  EXPECT_FALSE(s.is_blocked(63, 100.f));  // the side is free
  EXPECT_FALSE(s.is_blocked(20, 179.f));  // upper beams clear the car
  EXPECT_TRUE(laser_sensor(builtin_profile("kitti")).lasers.size() == 64);
  EXPECT_TRUE(laser_sensor(builtin_profile("durlar")).empty());
}

TEST(SimLasers, SplitRingsFollowsTheTurns) {
  PointCloud c = cones({{1.f, 0.2f}, {0.f, 0.2f}, {-1.f, 0.2f}}, 100);
  std::vector<int> r = split_rings(c);
  for (size_t i = 0; i < r.size(); ++i) ASSERT_EQ(r[i], int(i / 100)) << i;
  // A ring that only returns ahead (az 0..60): still one ring, and the next begins after it.
  PointCloud gap;
  for (size_t i = 0; i < c.size(); ++i)
    if (i / 100 != 1 || i % 100 < 17) gap.points.push_back(c.points[i]);
  r = split_rings(gap);
  EXPECT_EQ(r[100], 1);
  EXPECT_EQ(r[117], 2);
  EXPECT_EQ(r.back(), 2);
  gap.ring.assign(gap.size(), 7);  // a file with a ring field: taken as it is
  EXPECT_EQ(split_rings(gap), gap.ring);
}

TEST(SimLasers, FitLasersRecoversTheCones) {
  const std::vector<Laser> want = {{1.5f, 0.21f}, {-4.f, 0.2f}, {-20.f, 0.12f}};
  PointCloud c = cones(want, 2000);
  for (size_t i = 0; i < c.size(); i += 97) c.points[i].z += 3.f;  // strays: a return off the cone
  const std::vector<Laser> got = fit_lasers({c}, 4);
  ASSERT_EQ(got.size(), 4u);
  for (size_t k = 0; k < want.size(); ++k) {
    EXPECT_NEAR(got[k].elevation_deg, want[k].elevation_deg, 1e-3f) << k;
    EXPECT_NEAR(got[k].z_offset_m, want[k].z_offset_m, 1e-3f) << k;
  }
  EXPECT_EQ(got[3].elevation_deg, 0.f);  // no points: zeros
}

TEST(SimLasers, FitBlockedFindsTheAzimuthsThatNeverReturn) {
  PointCloud c = cones({{-20.f, 0.12f}, {-21.f, 0.12f}}, 2000);
  PointCloud cut;
  for (size_t i = 0; i < c.size(); ++i) {
    const float az = std::atan2(c.points[i].y, c.points[i].x) / kDeg;
    if (!(i >= 2000 && az >= 90.f && az < 100.f))
      cut.points.push_back(c.points[i]);  // ring 1 loses 90-100 deg
  }
  const std::vector<std::string> m = fit_blocked({cut}, 2, 2000, 0);
  ASSERT_EQ(m.size(), 2u);
  EXPECT_EQ(blocked_intervals(m[0]), "");
  EXPECT_EQ(blocked_intervals(m[1]), "90:100");
  EXPECT_EQ(blocked_mask("90:100"), m[1]);
  EXPECT_EQ(blocked_intervals(blocked_mask("-180:-170 20:24 170:180")), "-180:-170 20:24 170:180");
  EXPECT_EQ(fit_blocked({cut}, 2, 2000, 1)[0], "");  // rings before first_ring: never blocked
}

TEST(SimLasers, FitIntensityFindsEachLasersLine) {
  // Nine lasers see the same intensities; laser 4 reads them as 0.5 x + 0.1.
  std::vector<Laser> l(9, Laser{-10.f, 0.12f});
  for (size_t k = 0; k < l.size(); ++k) l[k].elevation_deg -= float(k);
  PointCloud c = cones(l, 4000, 0.5f, 3);
  for (auto& q : c.points) q.x *= 0.4f, q.y *= 0.4f, q.z *= 0.4f;  // within 20 m
  for (size_t i = 4 * 4000; i < 5 * 4000; ++i) c.points[i].intensity = 0.5f * c.points[i].intensity + 0.1f;
  fit_intensity({c}, l);
  // Lasers 0 and 8 have no odd neighbour: their lines are the reference.
  EXPECT_NEAR(l[4].gain / l[0].gain, 0.5f, 0.03f);
  EXPECT_NEAR(l[4].offset - l[0].offset, 0.1f, 0.02f);
  EXPECT_NEAR(l[0].gain, l[8].gain, 0.03f);
  EXPECT_NEAR(l[0].offset, l[8].offset, 0.02f);
  double mean_gain = 0, mean_offset = 0;
  for (const Laser& x : l) mean_gain += x.gain / 9, mean_offset += x.offset / 9;
  EXPECT_NEAR(mean_gain, 1.0, 1e-5);
  EXPECT_NEAR(mean_offset, 0.0, 1e-5);
}

// A beam straddling a depth edge (a box 3 m before a wall) reports a range between the two.
TEST(SimLasers, EdgeMixingPutsRangesBetweenTheSurfaces) {
  const RayTable rays = make_ray_table(builtin_profile("kitti"));
  SimConfig c = SimConfig::noise_free();
  c.ego_occlusion = false;
  auto between = [&](float mixing) {
    c.edge_mixing = mixing;
    size_t n = 0;
    for (const Point& q : simulate_points(edge_scene(), rays, c, 5).points)
      n += q.x > 17.7f && q.x < 19.8f &&
           q.z > -1.f;  // behind the box (16.5-17.5 m) and before the wall (20 m)
    return n;
  };
  EXPECT_EQ(between(0.f), 0u);
  EXPECT_GT(between(1.f), 10u);  // ~2 edges on each of ~24 lasers that see the box
}

// Lasers see one surface through their own calibration lines.
TEST(SimLasers, IntensityFollowsEachLasersCalibration) {
  const RayTable rays = make_ray_table(builtin_profile("kitti"));
  SimConfig c = SimConfig::noise_free();
  Scene s;
  s.prims.push_back(make_box(10.5f, 0.f, 5.f, 0.5f, 30.f, 5.f, 0.f, Material::Wall));
  build_grid(s);
  s.sensor.z = 5.f;  // every laser meets the wall before the ground
  const PointCloud pts = simulate_points(s, rays, c, 2);
  const std::vector<int> ring = split_rings(pts);
  std::vector<double> sum(64, 0), n(64, 0);
  for (size_t i = 0; i < pts.size(); ++i)
    if (std::fabs(pts.points[i].y) < 0.5f && pts.points[i].x > 9.f)  // on the wall, straight ahead
      sum[size_t(ring[i])] += pts.points[i].intensity, ++n[size_t(ring[i])];
  const auto& l = rays.lasers.lasers;
  // Head-on at ~10 m every laser reads the same x, so (i - offset) / gain agrees between lasers.
  std::vector<double> x;
  for (size_t k = 0; k < 64; ++k)
    if (n[k] > 0 && sum[k] / n[k] > 0.02) x.push_back((sum[k] / n[k] - l[k].offset) / l[k].gain);
  ASSERT_GT(x.size(), 50u);  // all but the lowest, which the bonnet blocks
  for (double v : x) EXPECT_NEAR(v, x[0], 0.03);
}
