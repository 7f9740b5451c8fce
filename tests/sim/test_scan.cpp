// Procedural scans: determinism, agreement with lidar's projection, and the
// statistics a street scan has.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "eval/baselines.h"
#include "lidar/profile.h"
#include "lidar/projection.h"
#include "sim/simulate.h"

using namespace tulip;

namespace {

RangeImage scan(const SensorProfile& p, uint64_t seed, const SimConfig& c = {}) {
  return simulate_scan(make_scene(seed, default_scene_config(p)), make_ray_table(p), c, seed);
}

// project() of the returned points gives the simulated image back. kitti:
// the reference's j+1 puts a pixel's point one column to the right, or across
// the bin edge beside it (see tests/lidar), so there every projected pixel
// must hold the range of its left neighbour, itself or the one two left.
void expect_projection_consistent(const SensorProfile& p) {
  const RangeImage img = scan(p, 11);
  const RangeImage back = project(scan_points(img, p), p);
  const bool kitti = p.model == BeamModel::Kitti;
  size_t valid = 0, wrong = 0, from_left = 0;
  for (int v = 0; v < p.rows; ++v)
    for (int u = 0; u < p.cols; ++u) {
      float got = back.at(v, u), want = img.at(v, u);
      auto same = [&](float a, float b) { return b > 0.f && std::fabs(a - b) <= 1e-4f * b; };
      if (!kitti) {
        if (want <= 0.f) continue;
        ++valid;
        wrong += !same(got, want);
        continue;
      }
      if (got <= 0.f) continue;
      ++valid;
      auto left = [&](int du) { return img.at(v, (u + p.cols - du) % p.cols); };
      if (same(got, left(1))) ++from_left;
      else if (!same(got, left(0)) && !same(got, left(2))) ++wrong;
    }
  EXPECT_GT(valid, img.size() / 3) << p.name;
  EXPECT_EQ(wrong, 0u) << p.name;
  if (kitti) {
    EXPECT_GT(from_left, valid / 2);
  }
}

struct Stats {
  double valid = 0, lowest_rows_valid = 0, top_rows_valid = 0, p10 = 0, p50 = 0, p90 = 0;
};

Stats stats_of(const RangeImage& img, bool row0_lowest) {
  Stats s;
  std::vector<float> r;
  size_t low = 0, top = 0;
  int n_rows = img.rows / 8;
  for (int v = 0; v < img.rows; ++v)
    for (int u = 0; u < img.cols; ++u) {
      float x = img.at(v, u);
      if (x <= 0.f) continue;
      r.push_back(x);
      int from_bottom = row0_lowest ? v : img.rows - 1 - v;
      low += from_bottom < n_rows, top += from_bottom >= img.rows - n_rows;
    }
  s.valid = double(r.size()) / img.size();
  s.lowest_rows_valid = double(low) / (size_t(n_rows) * img.cols);
  s.top_rows_valid = double(top) / (size_t(n_rows) * img.cols);
  std::sort(r.begin(), r.end());
  if (!r.empty()) s.p10 = r[r.size() / 10], s.p50 = r[r.size() / 2], s.p90 = r[r.size() * 9 / 10];
  return s;
}

}  // namespace

TEST(SimScan, SameSeedSameBytes) {
  const SensorProfile p = builtin_profile("kitti");
  SimConfig one = {}, many = {};
  one.threads = 1, many.threads = 3;
  const Scene s = make_scene(42, default_scene_config(p));
  const RayTable rays = make_ray_table(p);
  RangeImage a = simulate_scan(s, rays, one, 42), b = simulate_scan(s, rays, many, 42);
  RangeImage c = simulate_scan(make_scene(42, default_scene_config(p)), rays, one, 42);
  EXPECT_EQ(std::memcmp(a.range.data(), b.range.data(), a.size() * 4), 0);
  EXPECT_EQ(std::memcmp(a.intensity.data(), b.intensity.data(), a.size() * 4), 0);
  EXPECT_EQ(std::memcmp(a.range.data(), c.range.data(), a.size() * 4), 0);
  RangeImage d = simulate_scan(make_scene(43, default_scene_config(p)), rays, one, 43);
  EXPECT_NE(std::memcmp(a.range.data(), d.range.data(), a.size() * 4), 0);
}

TEST(SimScan, ProjectOfReturnedPointsGivesTheImageKitti) { expect_projection_consistent(builtin_profile("kitti")); }
TEST(SimScan, ProjectOfReturnedPointsGivesTheImageDurlar) { expect_projection_consistent(builtin_profile("durlar")); }
TEST(SimScan, ProjectOfReturnedPointsGivesTheImageCarla) {
  expect_projection_consistent(builtin_profile("carla", 64, 1024));
}

// What a street scan of a KITTI-like sensor with ideal beams (one ray per
// pixel) has: ground rings on the lowest beams, sky above, ranges spread from
// a few metres to tens. (How close the simulator comes to real scans is
// measured against real recordings with `tulip realism`, outside the unit tests.)
TEST(SimScan, StatisticsOfAStreetScan) {
  const SensorProfile p = builtin_profile("kitti");
  SimConfig ideal;
  ideal.laser_beams = false;
  Stats mean;
  const int n = 12;
  for (int k = 0; k < n; ++k) {
    Stats s = stats_of(scan(p, 100 + k, ideal), true);
    std::printf("seed %d: valid %.3f lowest rows %.3f top rows %.3f p10 %.1f p50 %.1f p90 %.1f\n", 100 + k, s.valid,
                s.lowest_rows_valid, s.top_rows_valid, s.p10, s.p50, s.p90);
    EXPECT_GT(s.lowest_rows_valid, 0.9) << "ground rings on the lowest beams, seed " << 100 + k;
    EXPECT_GT(s.p90, 2.0 * s.p10) << "ranges spread out, seed " << 100 + k;
    mean.valid += s.valid / n, mean.lowest_rows_valid += s.lowest_rows_valid / n;
    mean.top_rows_valid += s.top_rows_valid / n, mean.p10 += s.p10 / n, mean.p50 += s.p50 / n, mean.p90 += s.p90 / n;
  }
  EXPECT_GT(mean.valid, 0.6);                                    // most beams hit something
  EXPECT_LT(mean.valid, 0.98);                                   // but not every one: sky, far areas
  EXPECT_GT(mean.lowest_rows_valid, mean.top_rows_valid + 0.1);  // the upper beams see sky
  EXPECT_GT(mean.p10, 2.0);                                      // the near ground rings, in metres
  EXPECT_LT(mean.p10, 12.0);
  EXPECT_GT(mean.p90, 15.0);                                     // and far structures
}

// The HDL-64E's own lasers binned by the reference's projection: no laser
// reaches rows 0-2, rows 6, 13, 21 and 28 fall between two lasers of the lower
// block and fill only from near returns, the others fill (as in real KITTI
// scans); behind the car the lowest lasers end on its body.
TEST(SimScan, KittiRowsAreTheSensorsLasersBinned) {
  const SensorProfile p = builtin_profile("kitti");
  std::vector<double> row(size_t(p.rows), 0.0);
  double valid = 0, behind = 0;
  const int n = 8;
  for (int k = 0; k < n; ++k) {
    const RangeImage img = scan(p, 300 + k);
    for (int v = 0; v < p.rows; ++v)
      for (int u = 0; u < p.cols; ++u) {
        const bool ret = img.at(v, u) > 0.f;
        row[size_t(v)] += ret / double(n * p.cols), valid += ret / double(n * img.size());
        // kitti columns: azimuth 180 deg (straight behind) at the image's edges
        if (v >= 3 && v <= 10 && (u < 20 || u >= p.cols - 20)) behind += ret;
      }
  }
  for (int v = 0; v < 3; ++v) EXPECT_EQ(row[size_t(v)], 0.0) << "row " << v;
  for (int v : {6, 13, 21, 28}) EXPECT_LT(row[size_t(v)], 0.5) << "row " << v;
  double filled = 0;  // rows a laser's ground ring lands in (some, as row 38, only partly: near a bin edge)
  for (int v = 3; v < 50; ++v)
    if (v != 6 && v != 13 && v != 21 && v != 28) {
      EXPECT_GT(row[size_t(v)], 0.3) << "row " << v;
      filled += row[size_t(v)] / 43;
    }
  EXPECT_GT(filled, 0.7);
  EXPECT_EQ(behind, 0.0);  // the car's rear
  EXPECT_GT(valid, 0.65);
  EXPECT_LT(valid, 0.9);
}

TEST(SimScan, KittiImageIsTheProjectionOfTheLaserPoints) {
  const SensorProfile p = builtin_profile("kitti");
  const RayTable rays = make_ray_table(p);
  const Scene s = make_scene(17, default_scene_config(p));
  SimConfig c;
  c.threads = 2;
  const PointCloud pts = simulate_points(s, rays, c, 17);
  const RangeImage img = simulate_scan(s, rays, c, 17), back = project(pts, p);
  EXPECT_EQ(std::memcmp(img.range.data(), back.range.data(), img.size() * 4), 0);
  EXPECT_EQ(std::memcmp(img.intensity.data(), back.intensity.data(), img.size() * 4), 0);
  EXPECT_GT(pts.size(), img.size());  // ~2 firings per column: later points overwrite earlier ones
  // Stored ring by ring, each ring turning counter-clockwise from straight ahead, as KITTI's files.
  const std::vector<int> ring = split_rings(pts);
  EXPECT_EQ(ring.back(), 63);
  EXPECT_TRUE(std::is_sorted(ring.begin(), ring.end()));
  c.laser_beams = false;
  EXPECT_TRUE(simulate_points(s, rays, c, 17).points.empty());
}

namespace {
// Mean |bilinear(rows 0, 4, 8, ...) - truth| over all pixels, in metres.
double bilinear_mae(const std::vector<float>& truth, int rows, int cols) {
  std::vector<float> low;
  for (int v = 0; v < rows; v += 4) low.insert(low.end(), truth.begin() + size_t(v) * cols, truth.begin() + size_t(v + 1) * cols);
  const std::vector<float> up = upsample_rows(low, rows / 4, cols, 4, Interp::Bilinear);
  double sum = 0;
  for (size_t i = 0; i < truth.size(); ++i) sum += std::fabs(double(up[i]) - truth[i]);
  return sum / double(truth.size());
}
}  // namespace

TEST(SimScan, SixteenBeamsUnderBilinearAreMarkedlyWorseThanTheTruth) {
  const SensorProfile p = builtin_profile("kitti");
  const RayTable rays = make_ray_table(p);
  double sim = 0;
  const int n = 8;
  for (int k = 0; k < n; ++k)
    sim += bilinear_mae(simulate_scan(make_scene(200 + k, default_scene_config(p)), rays, SimConfig{}, 200 + k).range,
                        p.rows, p.cols) / n;
  std::printf("bilinear 16->64 MAE on simulated scans: %.3f m\n", sim);
  EXPECT_GT(sim, 0.5);  // metres: far above the 2 cm range noise, something to learn
  EXPECT_LT(sim, 5.0);  // but rows still related enough to interpolate
}
