// Projection against the reference's fixtures and self-consistency.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <set>

#include "lidar/npy.h"
#include "lidar/projection.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "tests/lidar/lidar_test_util.h"

using namespace tulip;

namespace {

const std::string kDir = std::string(TULIP_FIXTURES) + "/projection/";
constexpr double kPi = 3.14159265358979323846;

// Max |ours - reference| over all points, same order.
double max_point_error(const std::vector<float>& xyz, const NpyArray& ref) {
  EXPECT_EQ(ref.shape.size(), 2u);
  EXPECT_EQ(ref.dim(1), 3u);
  EXPECT_EQ(xyz.size(), ref.size());
  double worst = 0;
  for (size_t i = 0; i < std::min(xyz.size(), ref.size()); ++i)
    worst = std::max(worst, std::fabs(double(xyz[i]) - double(ref.data[i])));
  return worst;
}

void check_fixture(const std::string& image, const std::string& points, const SensorProfile& p) {
  const NpyArray img = read_npy(kDir + image);
  ASSERT_EQ(img.shape, (std::vector<size_t>{size_t(p.rows), size_t(p.cols)}));
  const NpyArray ref = read_npy(kDir + points);
  EXPECT_LE(max_point_error(unproject_normalized(img.data.data(), p), ref), 1e-4) << image;

  // The metre form gives the same points.
  RangeImage ri(p.rows, p.cols);
  for (size_t i = 0; i < ri.size(); ++i) ri.range[i] = img.data[i] * p.max_range;
  const PointCloud pc = unproject(ri, p);
  std::vector<float> xyz;
  for (const Point& q : pc.points) xyz.insert(xyz.end(), {q.x, q.y, q.z});
  EXPECT_LE(max_point_error(xyz, ref), 1e-4) << image;
}

PointCloud read_bin(const std::string& path) {
  const std::string b = read_file(path);
  PointCloud c;
  c.points.resize(b.size() / 16);
  std::memcpy(c.points.data(), b.data(), c.points.size() * 16);
  return c;
}


}  // namespace

TEST(Projection, KittiImageToPointsMatchesReference) {
  check_fixture("kitti_image_64x1024.npy", "kitti_points.npy", builtin_profile("kitti"));
}

TEST(Projection, CarlaImageToPointsMatchesReference) {
  check_fixture("carla_image_32x2048.npy", "carla_points.npy", builtin_profile("carla", 32, 2048));
}

TEST(Projection, DurlarImageToPointsMatchesReferenceDestaggered) {
  check_fixture("durlar_image_128x2048.npy", "durlar_points.npy", builtin_profile("durlar"));
}

TEST(Projection, KittiBinMatchesReferenceImage) {
  const SensorProfile p = builtin_profile("kitti");
  ProjectStats st;
  const RangeImage img = project(read_bin(kDir + "kitti_scan.bin"), p, &st);
  const NpyArray ref = read_npy(kDir + "kitti_scan_range_intensity_64x1024x2.npy");
  ASSERT_EQ(ref.shape, (std::vector<size_t>{64, 1024, 2}));
  size_t occupied_mismatch = 0, occupied = 0;
  double worst_r = 0, worst_i = 0;
  for (size_t i = 0; i < img.size(); ++i) {
    const bool ours = img.range[i] != 0.f || img.intensity[i] != 0.f;
    const bool theirs = ref.data[2 * i] != 0.f || ref.data[2 * i + 1] != 0.f;
    occupied += theirs;
    if (ours != theirs) ++occupied_mismatch;
    worst_r = std::max(worst_r, double(std::fabs(img.range[i] - ref.data[2 * i])));
    worst_i = std::max(worst_i, double(std::fabs(img.intensity[i] - ref.data[2 * i + 1])));
  }
  EXPECT_GT(occupied, 10000u);
  EXPECT_EQ(occupied_mismatch, 0u);
  EXPECT_LE(worst_r, 1e-5);
  EXPECT_LE(worst_i, 1e-5);
  EXPECT_EQ(st.input, 120000u);
  EXPECT_EQ(st.non_finite, 0u);
  EXPECT_EQ(st.projected + st.out_of_view, st.input);
}

namespace {

// A synthetic image with valid ranges everywhere except a few holes.
RangeImage synthetic_image(const SensorProfile& p) {
  RangeImage img(p.rows, p.cols);
  for (int v = 0; v < p.rows; ++v)
    for (int u = 0; u < p.cols; ++u) {
      const size_t i = size_t(v) * p.cols + u;
      img.range[i] = (u * 7 + v * 13) % 17 == 0 ? 0.f : 3.f + float((u * 31 + v * 17) % 500) / 10.f;
      img.intensity[i] = float((u + v) % 100) / 100.f;
    }
  return img;
}

void expect_round_trip(const SensorProfile& p) {
  const RangeImage img = synthetic_image(p);
  PointCloud pts = unproject(img, p);
  if (p.model != BeamModel::Ouster) {  // geometric profiles: drop the zero-range points
    PointCloud valid;
    for (const Point& q : pts.points)
      if (q.x != 0.f || q.y != 0.f || q.z != 0.f) valid.points.push_back(q);
    pts = valid;
  }
  ProjectStats st;
  const RangeImage back = project(pts, p, &st);
  EXPECT_EQ(st.out_of_view, 0u) << p.name;
  EXPECT_EQ(st.overwritten, 0u) << p.name;
  size_t wrong = 0;
  for (size_t i = 0; i < img.size(); ++i) {
    if (img.range[i] == 0.f) continue;
    if (std::fabs(back.range[i] - img.range[i]) > 1e-4f * img.range[i]) ++wrong;
    if (back.intensity[i] != img.intensity[i]) ++wrong;
  }
  EXPECT_EQ(wrong, 0u) << p.name << " " << p.rows << "x" << p.cols;
}

}  // namespace

TEST(Projection, CarlaRoundTripIsIdentityOnValidPixels) {
  expect_round_trip(builtin_profile("carla", 32, 2048));
  expect_round_trip(builtin_profile("carla", 128, 1024).downsampled(4));
}

TEST(Projection, DurlarRoundTripIsIdentityOnValidPixels) {
  expect_round_trip(builtin_profile("durlar"));
  expect_round_trip(builtin_profile("durlar").downsampled(4));
}

TEST(Projection, UniformCustomRoundTripIsIdentityOnValidPixels) {
  SensorProfile p;
  p.name = "custom";
  p.model = BeamModel::Uniform;
  p.rows = p.full_rows = 40;
  p.cols = 900;
  p.fov_up_deg = 10.f;
  p.fov_down_deg = -30.f;
  expect_round_trip(p);
  p.elevation_deg.clear();
  for (int i = 0; i < 40; ++i) p.elevation_deg.push_back(12.f - i * (i < 20 ? 0.5f : 1.2f));
  expect_round_trip(p);
}

TEST(Projection, KittiRoundTripKeepsTheReferenceOneColumnOffset) {
  const SensorProfile p = builtin_profile("kitti");
  const RangeImage img = synthetic_image(p);
  const RangeImage back = project(unproject(img, p), p);
  // The j+1 of the unprojection against trunc() of the projection: pixel
  // centres sit on bin edges, so a point lands one column right, or across
  // the edge in its own column or two to the right: the reference's quirk, kept.
  size_t from_left = 0, from_near = 0, filled = 0;
  for (int v = 0; v < p.rows; ++v)
    for (int u = 0; u < p.cols; ++u) {
      const float got = back.at(v, u);
      if (got == 0.f) continue;
      ++filled;
      auto from = [&](int du) { return std::fabs(img.at(v, (u + p.cols - du) % p.cols) - got) < 1e-3f; };
      if (from(1)) ++from_left;
      else if (from(0) || from(2)) ++from_near;
    }
  EXPECT_EQ(from_left + from_near, filled);
  EXPECT_GT(from_left, filled / 2);
}

TEST(Projection, LowResKittiUsesEveryFourthBeamOfTheFullGrid) {
  const SensorProfile full = builtin_profile("kitti");
  const SensorProfile low = builtin_profile("kitti", 16);
  EXPECT_EQ(low.rows, 16);
  EXPECT_EQ(low.row_stride, 4);
  for (int r = 0; r < 16; ++r) EXPECT_EQ(low.elevation_of_row(r), full.elevation_of_row(4 * r));
  // unproject of a low-res image = rows 0, 4, 8 .. of the full image's points.
  const RangeImage img = synthetic_image(full);
  RangeImage lo(16, 1024);
  for (int r = 0; r < 16; ++r)
    for (int u = 0; u < 1024; ++u) lo.at(r, u) = img.at(4 * r, u);
  const PointCloud a = unproject(img, full), b = unproject(lo, low);
  for (int r = 0; r < 16; ++r)
    for (int u = 0; u < 1024; ++u) {
      const Point &p = a.points[size_t(4 * r) * 1024 + u], &q = b.points[size_t(r) * 1024 + u];
      ASSERT_EQ(p.x, q.x);
      ASSERT_EQ(p.y, q.y);
      ASSERT_EQ(p.z, q.z);
    }
  // project onto the low-res grid keeps only the beams of the kept rows.
  ProjectStats st;
  const RangeImage plo = project(a, low, &st);
  const RangeImage pfull = project(a, full);
  for (int r = 0; r < 16; ++r)
    for (int u = 0; u < 1024; ++u) ASSERT_EQ(plo.at(r, u), pfull.at(4 * r, u));
  EXPECT_GT(st.out_of_view, st.projected);
}

TEST(Projection, BeamRayAgreesWithUnproject) {
  for (const SensorProfile& p : {builtin_profile("kitti"), builtin_profile("durlar"), builtin_profile("carla", 64, 1024),
                                 builtin_profile("durlar", 32)}) {
    RangeImage img(p.rows, p.cols);
    for (size_t i = 0; i < img.size(); ++i) img.range[i] = 5.f + float(i % 97);
    const PointCloud pts = unproject(img, p);
    const int W = p.cols;
    for (int v = 0; v < p.rows; v += 3)
      for (int u = 0; u < W; u += 37) {
        const BeamRay b = beam_ray(p, v, u);
        const float r = img.at(v, u);
        const int s = p.shift_of_row(v);
        const Point& q = pts.points[size_t(v) * W + (u + W - s) % W];
        const float n = std::sqrt(b.direction[0] * b.direction[0] + b.direction[1] * b.direction[1] +
                                  b.direction[2] * b.direction[2]);
        EXPECT_NEAR(n, 1.f, 1e-6f);
        EXPECT_NEAR(b.origin[0] + (r - b.range_offset) * b.direction[0], q.x, 1e-4f) << p.name;
        EXPECT_NEAR(b.origin[1] + (r - b.range_offset) * b.direction[1], q.y, 1e-4f) << p.name;
        EXPECT_NEAR(b.origin[2] + (r - b.range_offset) * b.direction[2], q.z, 1e-4f) << p.name;
      }
  }
  EXPECT_THROW(beam_ray(builtin_profile("kitti"), 64, 0), UsageError);
}

TEST(Projection, NonFinitePointsAreSkippedAndCounted) {
  const float nan = std::nanf(""), inf = INFINITY;
  PointCloud c;
  c.points = {{10, 0, 0, 0.5f}, {nan, 1, 1, 1}, {1, inf, 1, 1}, {1, 1, -inf, 1}, {0, 10, -1, 0.25f}};
  for (const char* name : {"kitti", "carla"}) {
    ProjectStats st;
    const RangeImage img = project(c, builtin_profile(name), &st);
    EXPECT_EQ(st.input, 5u);
    EXPECT_EQ(st.non_finite, 3u);
    EXPECT_EQ(st.projected, 2u) << name;
    for (float r : img.range) EXPECT_TRUE(std::isfinite(r));
  }
  // Ouster: a NaN point leaves its pixel empty.
  const SensorProfile d = builtin_profile("durlar");
  PointCloud o;
  o.points.assign(d.rows * size_t(d.cols), Point{5, 5, 1, 0.5f});
  o.points[7] = {nan, 0, 0, 1};
  ProjectStats st;
  const RangeImage img = project(o, d, &st);
  EXPECT_EQ(st.non_finite, 1u);
  EXPECT_EQ(st.projected, img.size() - 1);
}

TEST(Projection, LaterPointWinsAPixel) {
  PointCloud c;
  c.points = {{0, 10, -1, 0.1f}, {0, 20, -2, 0.9f}};  // same direction
  ProjectStats st;
  const RangeImage img = project(c, builtin_profile("kitti"), &st);
  EXPECT_EQ(st.overwritten, 1u);
  size_t n = 0;
  for (size_t i = 0; i < img.size(); ++i)
    if (img.range[i] != 0.f) {
      ++n;
      EXPECT_NEAR(img.range[i], std::sqrt(404.f), 1e-4f);
      EXPECT_EQ(img.intensity[i], 0.9f);
    }
  EXPECT_EQ(n, 1u);
}

TEST(Projection, KittiFarPointsKeepIntensityWithZeroRange) {
  PointCloud c;
  c.points = {{0, 130, -5, 0.7f}};
  const RangeImage img = project(c, builtin_profile("kitti"));
  size_t n = 0;
  for (size_t i = 0; i < img.size(); ++i)
    if (img.intensity[i] == 0.7f) {
      ++n;
      EXPECT_EQ(img.range[i], 0.f);
    }
  EXPECT_EQ(n, 1u);
}

TEST(Projection, DurlarNeedsAFullStaggeredScan) {
  PointCloud c;
  c.points.resize(1000);
  EXPECT_THROW(project(c, builtin_profile("durlar")), DataError);
}

TEST(Projection, ImageShapeMustFitTheProfile) {
  EXPECT_THROW(unproject(RangeImage(32, 1024), builtin_profile("kitti")), DataError);
}

TEST(Projection, KittiFastPathAgreesWithTheLiteralRule) {
  // The reference's rule written out literally as numpy runs it on float32
  // arrays (every step rounded to float32, numpy's arctan2), against project()
  // on 400k random points concentrated on bin edges, where an approximation
  // would slip.
  const SensorProfile p = builtin_profile("kitti");
  uint64_t s = 12345;
  auto uni = [&] {
    s = s * 6364136223846793005ull + 1442695040888963407ull;
    return double(s >> 11) / double(1ull << 53);
  };
  PointCloud c;
  for (int i = 0; i < 400000; ++i) {
    const int row = int(uni() * 70) - 3, col = int(uni() * 1024);
    const double jitter = (uni() - 0.5) * (i % 2 ? 1e-4 : 1.0);
    const double v = (row + 0.5 + jitter) * 26.8 / 63 - 24.8, h = 90 - (col - 512 + jitter) * 360.0 / 1024;
    const double r = 1 + uni() * 130, vr = v * kPi / 180, hr = h * kPi / 180;
    c.points.push_back({float(std::sin(hr) * std::cos(vr) * r), float(std::cos(hr) * std::cos(vr) * r),
                        float(std::sin(vr) * r), float(i)});
  }
  const RangeImage img = project(c, p);
  RangeImage want(64, 1024);
  for (const Point& q : c.points) {
    const float xy = std::sqrt(q.x * q.x + q.y * q.y);
    const float va = reference_atan2f(q.z, xy) * 180.f / float(kPi);
    const float rowf = std::nearbyint((va + 24.8f) / float(26.8 / 63));
    const float ha = reference_atan2f(q.x, q.y) * 180.f / float(kPi);
    int col = -int(std::trunc((ha - 90.f) / float(360.0 / 1024))) + 512;
    if (col >= 1024) col -= 1024;
    if (!(rowf >= 0 && rowf < 64) || col < 0 || col >= 1024) continue;
    const size_t pix = size_t(rowf) * 1024 + col;
    const float range = std::sqrt(q.x * q.x + q.y * q.y + q.z * q.z);
    want.range[pix] = range > 120.f ? 0.f : range;
    want.intensity[pix] = q.intensity;
  }
  size_t differ = 0;
  for (size_t i = 0; i < img.size(); ++i) differ += img.intensity[i] != want.intensity[i] || img.range[i] != want.range[i];
  EXPECT_EQ(differ, 0u);
}

TEST(Projection, KittiColumnFollowsNumpyFloat32AtABinEdge) {
  // A real KITTI return on a column edge, in numpy's float32 steps:
  // arctan2(x, y) = 0x1.420366p+0 (numpy's kernel; the correctly rounded
  // atan2f is 0x1.420364p+0), * 180 = 0x1.c4d4c8p+7, / pi = 0x1.204802p+6
  // (72.0703278 deg), (phi - 90) / 0.3515625 = -50.9999771, trunc -> -50,
  // col = 50 + 512 = 562. Float64 angles give exactly -51 and column 563.
  const Point q{5.18599987f, 1.67799997f, -1.68499994f, 0.5f};
  EXPECT_EQ(reference_atan2f(q.x, q.y), 0x1.420366p+0f);
  const float phi = reference_atan2f(q.x, q.y) * 180.f / 3.14159265358979323846f;
  EXPECT_EQ(phi, 0x1.204802p+6f);
  EXPECT_EQ((phi - 90.f) / 0.3515625f, -50.9999771f);
  PointCloud c;
  c.points = {q};
  const RangeImage img = project(c, builtin_profile("kitti"));
  int col = -1;
  for (int u = 0; u < 1024; ++u)
    if (img.at(18, u) != 0.f) col = u;
  EXPECT_EQ(col, 562);
}

TEST(Projection, KittiRowRoundsHalfToEvenAsNumpy) {
  // Elevations whose float32 bin coordinate (va + 24.8) / (26.8/63) is
  // exactly k + 0.5: numpy.round gives the even neighbour.
  const struct {
    float z;
    int row;
  } cases[] = {{-0x1.0e2898p+3f, 4}, {-0x1.a4fffp+2f, 16}, {-0x1.90099cp+2f, 18}};
  for (const auto& t : cases) {
    const float va = reference_atan2f(t.z, 20.f) * 180.f / 3.14159265358979323846f;
    EXPECT_EQ(std::fmod((va + 24.8f) / float(26.8 / 63), 1.f), 0.5f) << t.z;
    PointCloud c;
    c.points = {{20.f, 0.f, t.z, 1.f}};
    const RangeImage img = project(c, builtin_profile("kitti"));
    int row = -1;
    for (int r = 0; r < 64; ++r)
      for (int u = 0; u < 1024; ++u)
        if (img.at(r, u) != 0.f) row = r;
    EXPECT_EQ(row, t.row) << t.z;
  }
}

TEST(Projection, ReferenceAtan2IsAtan2WithinAFewUlp) {
  uint64_t s = 99;
  for (int i = 0; i < 200000; ++i) {
    s = s * 6364136223846793005ull + 1442695040888963407ull;
    const float y = float(int32_t(s >> 32)) / 1e6f;
    s = s * 6364136223846793005ull + 1442695040888963407ull;
    const float x = float(int32_t(s >> 32)) / 1e6f;
    const double want = std::atan2(double(y), double(x));
    ASSERT_NEAR(reference_atan2f(y, x), want, 4 * 2.4e-7 * std::max(1.0, std::fabs(want))) << y << " " << x;
  }
  EXPECT_EQ(reference_atan2f(0.f, -1.f), std::atan2(0.f, -1.f));  // special values: the exact path
  EXPECT_EQ(reference_atan2f(1.f, 0.f), std::atan2(1.f, 0.f));
}

namespace {

// A Pandar64-like scan stored column by column, with ring = beam (0 lowest)
// and intensity = ring. Real beams sit up to a tenth of a degree off their
// table entry, as much as the 0.167-degree spacing near the horizon allows.
PointCloud pandar_like(const SensorProfile& p, double beam_error_deg) {
  PointCloud c;
  for (int j = 0; j < p.cols; ++j)
    for (int ring = 0; ring < p.full_rows; ++ring) {
      const double err = (ring % 3 - 1) * beam_error_deg;
      const double el = (p.elevation_of_full_row(p.full_row_of_ring(ring)) + err) * kPi / 180;
      const double az = j * 2 * kPi / p.cols, r = 10 + (ring * 7 + j) % 50;
      c.points.push_back({float(r * std::cos(el) * std::cos(az)), float(r * std::cos(el) * std::sin(az)),
                          float(r * std::sin(el)), float(ring)});
      c.ring.push_back(ring);
    }
  return c;
}

// Rings per image row (by intensity), and rows per ring.
void rows_and_rings(const RangeImage& img, std::vector<std::set<int>>& rings_of_row, std::vector<std::set<int>>& rows_of_ring,
                    int rings) {
  rings_of_row.assign(size_t(img.rows), {});
  rows_of_ring.assign(size_t(rings), {});
  for (int r = 0; r < img.rows; ++r)
    for (int u = 0; u < img.cols; ++u)
      if (img.at(r, u) != 0.f) {
        const int ring = int(img.intensity[size_t(r) * img.cols + u]);
        rings_of_row[size_t(r)].insert(ring);
        rows_of_ring[size_t(ring)].insert(r);
      }
}

}  // namespace

TEST(Projection, RingFieldKeepsOneRowPerRing) {
  const SensorProfile p = builtin_profile("pandar64");
  ASSERT_EQ(p.row_source, RowSource::Ring);
  const PointCloud c = pandar_like(p, 0.1);
  ProjectStats st;
  const RangeImage img = project(c, p, &st);
  EXPECT_EQ(st.rows_from, RowSource::Ring);
  EXPECT_EQ(st.projected, c.size());
  EXPECT_EQ(st.overwritten, 0u);
  std::vector<std::set<int>> rings_of_row, rows_of_ring;
  rows_and_rings(img, rings_of_row, rows_of_ring, 64);
  for (int r = 0; r < 64; ++r) {
    ASSERT_EQ(rings_of_row[size_t(r)].size(), 1u) << "row " << r;    // no two rings merged
    EXPECT_EQ(*rings_of_row[size_t(r)].begin(), 63 - r) << "row " << r;  // row 0 = top = ring 63
  }
  // Rows by elevation swap or merge the dense horizon beams.
  ProjectOptions by_elevation;
  by_elevation.row_source = RowSource::Elevation;
  rows_and_rings(project(c, p, by_elevation), rings_of_row, rows_of_ring, 64);
  size_t wrong_rows = 0;
  for (int r = 0; r < 64; ++r) wrong_rows += rings_of_row[size_t(r)] != std::set<int>{63 - r};
  EXPECT_GT(wrong_rows, 10u);
  // The low-res grid keeps full rows 0, 4, ...: rings 63, 59, ...
  const RangeImage low = project(c, p.downsampled(4));
  rows_and_rings(low, rings_of_row, rows_of_ring, 64);
  for (int r = 0; r < 16; ++r) EXPECT_EQ(rings_of_row[size_t(r)], (std::set<int>{63 - 4 * r})) << r;
}

TEST(Projection, RingFieldErrorsNameTheField) {
  const SensorProfile p = builtin_profile("pandar64");
  PointCloud c = pandar_like(p, 0);
  PointCloud no_ring = c;
  no_ring.ring.clear();
  tulip::testing::expect_error([&] { project(no_ring, p); }, "no ring field", "Hesai Pandar64");
  PointCloud bad = c;
  bad.ring[5] = 64;
  tulip::testing::expect_error([&] { project(bad, p); }, "point 5 has ring 64", "outside 0..63 of profile pandar64");
  bad.ring.pop_back();
  tulip::testing::expect_error([&] { project(bad, p); }, "the ring field has " + std::to_string(c.size() - 1),
                               "entries for " + std::to_string(c.size()) + " points");
  // Rows by elevation on request need no ring; a ring map decides rows itself.
  ProjectOptions o;
  o.row_source = RowSource::Elevation;
  EXPECT_NO_THROW(project(no_ring, p, o));
  o.row_source = RowSource::Ring;
  o.ring_rows.assign(64, -1);
  o.ring_rows[10] = 2;
  ProjectStats st;
  const RangeImage one = project(c, p, o, &st);
  EXPECT_EQ(st.projected, size_t(p.cols));
  for (int u = 0; u < p.cols; u += 101) EXPECT_EQ(one.intensity[size_t(2) * p.cols + u], 10.f);
  o.ring_rows.resize(10);
  EXPECT_THROW(project(c, p, o), DataError);
  // Point order is for Ouster profiles only.
  o.row_source = RowSource::PointOrder;
  EXPECT_THROW(project(c, p, o), UsageError);
}
