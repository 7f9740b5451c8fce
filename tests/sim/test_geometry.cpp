// Analytic scenes: a flat ground and one wall give ranges we can compute by hand.
#include <gtest/gtest.h>

#include <cmath>

#include "lidar/profile.h"
#include "lidar/projection.h"
#include "sim/raycast.h"
#include "sim/simulate.h"

using namespace tulip;

namespace {

// Ground z = 0 everywhere; a wall whose face is the plane x = wall_x for
// |y| < 30, 0 < z < 8; the sensor 1.73 m above the origin, level.
Scene wall_scene(float wall_x) {
  Scene s;
  s.prims.push_back(make_box(wall_x + 0.5f, 0.f, 4.f, 0.5f, 30.f, 4.f, 0.f, Material::Wall));
  build_grid(s);
  s.sensor = SensorPose{};
  s.sensor.z = 1.73f;
  return s;
}

// The expected range of a beam, from the ray alone.
float analytic_range(const BeamRay& b, float sensor_z, float wall_x) {
  const float o[3] = {b.origin[0], b.origin[1], b.origin[2] + sensor_z};
  const float* d = b.direction;
  float t = INFINITY;
  if (d[2] < 0.f) t = -o[2] / d[2];
  if (d[0] > 0.f) {
    float tw = (wall_x - o[0]) / d[0];
    float y = o[1] + tw * d[1], z = o[2] + tw * d[2];
    if (tw < t && std::fabs(y) < 30.f && z > 0.f && z < 8.f) t = tw;
  }
  return t + b.range_offset;
}

// One ideal ray per pixel (kitti's lasers are checked below).
void expect_analytic(const SensorProfile& p) {
  const float wall_x = 15.f;
  Scene s = wall_scene(wall_x);
  SimConfig c = SimConfig::noise_free();
  c.min_range = 0.f;
  c.laser_beams = false;
  const RayTable rays = make_ray_table(p);
  RangeImage img = simulate_scan(s, rays, c, 7);
  size_t checked = 0, wall = 0, bad = 0;
  for (int r = 0; r < p.rows; ++r)
    for (int col = 0; col < p.cols; ++col) {
      float want = analytic_range(rays.rays[size_t(r) * p.cols + col], s.sensor.z, wall_x);
      if (!(want <= p.max_range)) {
        bad += img.at(r, col) != 0.f;  // beyond max range or sky: no return
        continue;
      }
      ++checked;
      wall += std::fabs(want - wall_x) < 6.f;
      if (std::fabs(img.at(r, col) - want) > 1e-3f * want + 1e-4f) ++bad;
    }
  EXPECT_EQ(bad, 0u) << p.name;
  EXPECT_GT(checked, img.size() / 4) << p.name;
  EXPECT_GT(wall, size_t(p.cols) / 8) << p.name;  // the wall is really in view
}

}  // namespace

TEST(SimGeometry, FlatGroundAndWallGiveAnalyticRangesKitti) { expect_analytic(builtin_profile("kitti")); }
TEST(SimGeometry, FlatGroundAndWallGiveAnalyticRangesDurlar) { expect_analytic(builtin_profile("durlar")); }
TEST(SimGeometry, FlatGroundAndWallGiveAnalyticRangesCarla) { expect_analytic(builtin_profile("carla", 64, 1024)); }

// kitti's lasers: every point lies on the ground or the wall, on its
// laser's cone (from the laser's origin height, at its elevation).
TEST(SimGeometry, FlatGroundAndWallGiveAnalyticPointsOfTheLasers) {
  const SensorProfile p = builtin_profile("kitti");
  const float wall_x = 15.f;
  const Scene s = wall_scene(wall_x);
  SimConfig c = SimConfig::noise_free();
  c.min_range = 0.f;
  c.ego_occlusion = false;
  const RayTable rays = make_ray_table(p);
  const PointCloud pts = simulate_points(s, rays, c, 7);
  const std::vector<int> ring = split_rings(pts);
  size_t ground = 0, wall = 0, other = 0;
  for (size_t i = 0; i < pts.size(); ++i) {
    const Point& q = pts.points[i];
    const Laser& l = rays.lasers.lasers.at(size_t(ring[i]));
    const float xy = std::sqrt(q.x * q.x + q.y * q.y);
    EXPECT_NEAR(q.z, l.z_offset_m + xy * std::tan(l.elevation_deg * 3.14159265f / 180.f), 1e-3f) << i;
    if (std::fabs(q.z + s.sensor.z) < 1e-3f) ++ground;
    else if (std::fabs(q.x - wall_x) < 1e-3f) ++wall;
    else ++other;
  }
  EXPECT_EQ(other, 0u);
  EXPECT_GT(ground, 40u * 2000);  // the lower block and more sees the ground in every direction
  EXPECT_GT(wall, 2000u);
  c.ego_occlusion = true;  // the car's body and mount take some of the lowest beams
  EXPECT_LT(simulate_points(s, rays, c, 7).size(), pts.size() - 1000);
}

TEST(SimGeometry, RayTableIsLidarsBeamRay) {
  for (const SensorProfile& p : {builtin_profile("kitti"), builtin_profile("durlar"), builtin_profile("carla", 32, 1024)}) {
    const RayTable t = make_ray_table(p);
    ASSERT_EQ(t.rays.size(), size_t(p.rows) * p.cols);
    for (size_t i = 0; i < t.rays.size(); i += 97) {
      const BeamRay want = beam_ray(p, int(i / p.cols), int(i % p.cols));
      for (int a = 0; a < 3; ++a) {
        EXPECT_NEAR(t.rays[i].origin[a], want.origin[a], 1e-5f) << p.name << " pixel " << i;
        EXPECT_NEAR(t.rays[i].direction[a], want.direction[a], 1e-5f) << p.name << " pixel " << i;
      }
      EXPECT_EQ(t.rays[i].range_offset, want.range_offset);
    }
  }
}

TEST(SimGeometry, RangeNoiseHasTheConfiguredSpread) {
  const SensorProfile p = builtin_profile("kitti");
  Scene s = wall_scene(12.f);
  RayTable rays = make_ray_table(p);
  SimConfig exact = SimConfig::noise_free(), noisy = exact;
  exact.laser_beams = noisy.laser_beams = false;  // pixel by pixel
  noisy.range_noise_m = 0.03f;
  RangeImage a = simulate_scan(s, rays, exact, 1), b = simulate_scan(s, rays, noisy, 1);
  double sum = 0, sum2 = 0;
  size_t n = 0;
  for (size_t i = 0; i < a.size(); ++i)
    if (a.range[i] > 0.f && b.range[i] > 0.f) {
      double e = double(b.range[i]) - a.range[i];
      sum += e, sum2 += e * e, ++n;
    }
  ASSERT_GT(n, 10000u);
  double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean);
  EXPECT_NEAR(mean, 0.0, 0.002);
  EXPECT_NEAR(sd, 0.03, 0.003);
}

// Weaker echoes from farther: the spread grows by range_noise_per_m.
TEST(SimGeometry, RangeNoiseGrowsWithRange) {
  const SensorProfile p = builtin_profile("kitti");
  const RayTable rays = make_ray_table(p);
  SimConfig exact = SimConfig::noise_free(), noisy = exact;
  exact.laser_beams = noisy.laser_beams = false;
  noisy.range_noise_m = 0.01f, noisy.range_noise_per_m = 0.001f;
  for (float wall_x : {10.f, 40.f}) {
    Scene s = wall_scene(wall_x);
    s.prims[0].c[2] = 30.f, s.prims[0].h[2] = 30.f;  // a tall wall: many beams on it at 40 m too
    build_grid(s);
    const RangeImage a = simulate_scan(s, rays, exact, 1), b = simulate_scan(s, rays, noisy, 1);
    double sum2 = 0, range = 0;
    size_t n = 0;
    for (size_t i = 0; i < a.size(); ++i)
      if (a.range[i] > wall_x - 0.5f && a.range[i] < 1.2f * wall_x && b.range[i] > 0.f)  // on the wall
        sum2 += double(b.range[i] - a.range[i]) * (b.range[i] - a.range[i]), range += a.range[i], ++n;
    ASSERT_GT(n, 2000u) << wall_x;
    EXPECT_NEAR(std::sqrt(sum2 / n), 0.01 + 0.001 * range / n, 0.002) << wall_x;
  }
}

TEST(SimGeometry, NoReturnBeyondMaxRangeOrOnSky) {
  const SensorProfile p = builtin_profile("kitti");
  Scene s = wall_scene(40.f);
  SimConfig c = SimConfig::noise_free();
  c.max_range = 30.f;
  RangeImage img = simulate_scan(s, make_ray_table(p), c, 3);
  size_t upward_returns = 0;
  for (int r = 0; r < p.rows; ++r)
    for (int col = 0; col < p.cols; ++col) {
      EXPECT_LE(img.at(r, col), 30.f);
      if (beam_ray(p, r, col).direction[2] > 0.f) upward_returns += img.at(r, col) > 0.f;
    }
  EXPECT_EQ(upward_returns, 0u);  // the wall is beyond 30 m, the rest is sky
}

TEST(SimGeometry, PrimitivesAreHitFromOutside) {
  Scene s;
  s.prims.push_back(make_box(10, 0, 1, 1, 1, 1, 0.7f, Material::Wall));
  s.prims.push_back(make_cylinder(0, 10, 0, 3, 0.5f, Material::Metal));
  s.prims.push_back(make_ellipsoid(-10, 0, 1.5f, 2, 2, 1, Material::Foliage));
  build_grid(s);
  TraceScratch sc;
  Hit h;
  const float o[3] = {0, 0, 1};
  const float to_cyl[3] = {0, 1, 0}, to_ell[3] = {-1, 0, 0}, up[3] = {0, 0, 1}, to_box[3] = {1, 0, 0};
  ASSERT_TRUE(trace(s, o, to_cyl, 100.f, 1, sc, h));
  EXPECT_NEAR(h.t, 9.5f, 1e-4f);
  EXPECT_NEAR(h.normal[1], -1.f, 1e-4f);
  ASSERT_TRUE(trace(s, o, to_ell, 100.f, 1, sc, h));  // at z = 1 the ellipse's half width is 2*sqrt(3/4)
  EXPECT_NEAR(h.t, 10.f - std::sqrt(3.f), 1e-3f);
  EXPECT_NEAR(h.normal[0], 1.f, 0.5f);
  EXPECT_FALSE(trace(s, o, up, 100.f, 1, sc, h));
  // The box turned by 0.7 rad: the ray enters its local -x face, 1/cos(0.7) before the centre.
  ASSERT_TRUE(trace(s, o, to_box, 100.f, 1, sc, h));
  EXPECT_NEAR(h.t, 10.f - 1.f / std::cos(0.7f), 1e-3f);
  EXPECT_NEAR(h.normal[0], -std::cos(0.7f), 1e-4f);
  EXPECT_NEAR(h.normal[1], -std::sin(0.7f), 1e-4f);
  EXPECT_FALSE(trace(s, o, to_box, 8.f, 1, sc, h));  // t_max cuts it off
}

TEST(SimGeometry, CurbFaceAndRaisedSidewalk) {
  Scene s;
  s.ground.roads.push_back({-1e5f, 1e5f, -4.f, 4.f});
  s.ground.curb_height = 0.15f;
  TraceScratch sc;
  Hit h;
  // From 0.1 m above the road toward +y: the curb face at y = 4.
  const float o[3] = {0, 0, 0.1f}, d[3] = {0, 1, 0};
  ASSERT_TRUE(trace(s, o, d, 100.f, 1, sc, h));
  EXPECT_NEAR(h.t, 4.f, 1e-4f);
  EXPECT_NEAR(h.normal[1], -1.f, 1e-6f);
  EXPECT_EQ(h.material, Material::Concrete);
  // From above, a steep ray lands on the sidewalk at its raised height.
  const float o2[3] = {0, 0, 2.f}, d2[3] = {0, 0.96f, -0.28f};
  ASSERT_TRUE(trace(s, o2, d2, 100.f, 1, sc, h));
  EXPECT_NEAR(o2[2] + h.t * d2[2], 0.15f, 1e-4f);
  EXPECT_NEAR(ground_height(s.ground, 0, 5), 0.15f, 1e-6f);
  EXPECT_NEAR(ground_height(s.ground, 0, 3), 0.f, 1e-6f);
}
