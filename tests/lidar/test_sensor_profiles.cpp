// Built-in sensor profiles (manufacturers' tables), row sources, and the
// Ouster metadata profile.
#include <gtest/gtest.h>

#include <cmath>
#include <map>

#include "lidar/projection.h"
#include "tests/lidar/lidar_test_util.h"

using namespace tulip;
using tulip::testing::expect_error;
using tulip::testing::Scratch;
using tulip::testing::write_bytes;

namespace {

constexpr double kPi = 3.14159265358979323846;

// Elevations of every full-grid row, top to bottom as the profile stores them.
std::vector<float> elevations(const SensorProfile& p) {
  std::vector<float> e;
  for (int r = 0; r < p.full_rows; ++r) e.push_back(p.elevation_of_full_row(r));
  return e;
}

}  // namespace

TEST(SensorProfiles, EveryBuiltinResolvesWithItsFacts) {
  const struct {
    const char* name;
    int rows, cols;
    RowSource rows_from;
    float top, bottom;
  } facts[] = {
      {"vlp16", 16, 1024, RowSource::Elevation, 15.f, -15.f},
      {"vlp32c", 32, 1024, RowSource::Ring, 15.f, -25.f},
      {"hdl32", 32, 1024, RowSource::Ring, 10.67f, -30.67f},
      {"pandar64", 64, 1800, RowSource::Ring, 14.882f, -24.897f},
      {"os1-64", 64, 1024, RowSource::Ring, 16.611f, -16.611f},
      {"os1-128", 128, 1024, RowSource::Ring, 21.2f, -21.2f},
  };
  for (const auto& f : facts) {
    const SensorProfile p = resolve_profile(f.name);
    EXPECT_EQ(p.name, f.name);
    EXPECT_FALSE(p.sensor.empty()) << f.name;
    EXPECT_EQ(p.rows, f.rows) << f.name;
    EXPECT_EQ(p.full_rows, f.rows) << f.name;
    EXPECT_EQ(p.cols, f.cols) << f.name;
    EXPECT_EQ(p.row_source, f.rows_from) << f.name;
    EXPECT_NEAR(p.elevation_of_row(0), f.top, 1e-4) << f.name;  // row 0 = top beam
    EXPECT_NEAR(p.elevation_of_row(p.rows - 1), f.bottom, 1e-4) << f.name;
    EXPECT_FALSE(p.rows_ascend()) << f.name;
    const std::vector<float> e = elevations(p);
    for (size_t i = 1; i < e.size(); ++i) ASSERT_LT(e[i], e[i - 1]) << f.name << " row " << i;
    EXPECT_GT(p.max_range, p.min_range);
    EXPECT_FLOAT_EQ(p.valid_min, p.min_range / p.max_range);
    // Low-res grids of every builtin: every 4th row.
    const SensorProfile lo = builtin_profile(f.name, f.rows / 4);
    EXPECT_EQ(lo.row_stride, 4);
    EXPECT_EQ(lo.elevation_of_row(1), p.elevation_of_row(4));
  }
  EXPECT_NE(builtin_profile_names().find("pandar64"), std::string::npos);
}

TEST(SensorProfiles, VelodyneTablesAreTheManuals) {
  const SensorProfile v16 = builtin_profile("vlp16");
  for (int r = 0; r < 16; ++r) EXPECT_FLOAT_EQ(v16.elevation_of_row(r), 15.f - 2.f * r);
  const SensorProfile v32 = builtin_profile("vlp32c");
  EXPECT_FLOAT_EQ(v32.elevation_of_row(11), 0.f);
  EXPECT_FLOAT_EQ(v32.elevation_of_row(30), -15.639f);
  EXPECT_NEAR(v32.elevation_of_row(10) - v32.elevation_of_row(11), 0.333, 1e-3);  // dense at the horizon
  const SensorProfile h32 = builtin_profile("hdl32");
  EXPECT_NEAR(h32.elevation_of_row(0) - h32.elevation_of_row(1), 41.34 / 31, 1e-4);  // uniform
  EXPECT_EQ(builtin_profile("vlp16", 0, 1800).cols, 1800);                           // any column count
}

TEST(SensorProfiles, Pandar64TableAndRingOrder) {
  const SensorProfile p = builtin_profile("pandar64");
  EXPECT_EQ(p.model, BeamModel::Uniform);
  EXPECT_FALSE(p.ring0_is_top);  // Hesai's ring 0 is the lowest beam
  EXPECT_EQ(p.full_row_of_ring(0), 63);
  EXPECT_EQ(p.full_row_of_ring(63), 0);
  EXPECT_EQ(p.full_row_of_ring(64), -1);
  EXPECT_EQ(p.full_row_of_ring(-1), -1);
  EXPECT_FLOAT_EQ(p.elevation_of_full_row(p.full_row_of_ring(0)), -24.897f);
  EXPECT_FLOAT_EQ(p.elevation_of_full_row(p.full_row_of_ring(63)), 14.882f);
  // Non-uniform: 0.17 deg apart near the horizon, 6 at the bottom.
  float smallest = 90, largest = 0;
  for (int r = 1; r < 64; ++r) {
    const float d = p.elevation_of_row(r - 1) - p.elevation_of_row(r);
    smallest = std::min(smallest, d), largest = std::max(largest, d);
  }
  EXPECT_LT(smallest, 0.18f);
  EXPECT_GT(largest, 5.9f);
}

TEST(SensorProfiles, Hdl64IsTheKittiProjectionExactly) {
  const SensorProfile k = builtin_profile("kitti"), h = builtin_profile("hdl64");
  EXPECT_EQ(h.name, "hdl64");
  EXPECT_EQ(h.model, BeamModel::Kitti);
  PointCloud c;
  uint64_t s = 7;
  for (int i = 0; i < 20000; ++i) {
    s = s * 6364136223846793005ull + 1442695040888963407ull;
    const double az = double(s >> 11) / double(1ull << 53) * 2 * kPi, el = (double(s % 1000) / 1000 * 27 - 25) * kPi / 180;
    const double r = 2 + double(s % 7919) / 100;
    c.points.push_back({float(r * std::cos(el) * std::cos(az)), float(r * std::cos(el) * std::sin(az)),
                        float(r * std::sin(el)), float(i)});
  }
  const RangeImage a = project(c, k), b = project(c, h);
  EXPECT_EQ(a.range, b.range);
  EXPECT_EQ(a.intensity, b.intensity);
  const PointCloud ua = unproject(a, k), ub = unproject(a, h);
  for (size_t i = 0; i < ua.size(); ++i) ASSERT_EQ(ua.points[i].x, ub.points[i].x);
  EXPECT_EQ(builtin_profile("hdl64", 16).row_stride, 4);
}

TEST(SensorProfiles, OusterNominalProfilesScaleWithTheMode) {
  const SensorProfile o = builtin_profile("os1-64");
  EXPECT_EQ(o.model, BeamModel::Ouster);
  EXPECT_TRUE(o.ring0_is_top);
  EXPECT_EQ(o.full_row_of_ring(0), 0);
  EXPECT_EQ(o.shift_of_row(0), 18);
  EXPECT_EQ(o.shift_of_row(3), 0);
  EXPECT_EQ(builtin_profile("os1-64", 0, 2048).shift_of_row(0), 36);
  EXPECT_EQ(builtin_profile("os1-128", 0, 512).shift_of_row(0), 12);
  expect_error<UsageError>([] { builtin_profile("os1-64", 0, 1000); }, "os1-64", "512, 1024 or 2048");
  expect_error<UsageError>([] { builtin_profile("pandar64", 48); }, "pandar64", "not 48");
}

namespace {

// An old-layout Ouster metadata file (no data_format: gen-1 defaults).
std::string ouster_metadata_json(int beams) {
  std::string alt, az;
  for (int i = 0; i < beams; ++i) {
    alt += (i ? ", " : "") + std::to_string(10.0 - i * 2.5);
    az += std::string(i ? ", " : "") + (i % 4 == 0 ? "3.164" : i % 4 == 1 ? "1.055" : i % 4 == 2 ? "-1.055" : "-3.164");
  }
  return "{\"beam_altitude_angles\": [" + alt + "], \"beam_azimuth_angles\": [" + az + "], \"lidar_mode\": \"1024x10\"}";
}

}  // namespace

TEST(SensorProfiles, OusterMetadataFileIsAProfile) {
  Scratch dir;
  write_bytes(dir / "os1.json", ouster_metadata_json(8));
  const SensorProfile p = resolve_profile(dir / "os1.json");
  EXPECT_EQ(p.name, "os1");
  EXPECT_EQ(p.model, BeamModel::Ouster);
  EXPECT_EQ(p.row_source, RowSource::Ring);
  EXPECT_EQ(p.rows, 8);
  EXPECT_EQ(p.cols, 1024);
  EXPECT_FLOAT_EQ(p.elevation_of_row(0), 10.f);
  EXPECT_FLOAT_EQ(p.elevation_of_row(7), -7.5f);
  EXPECT_EQ(p.shift_of_row(0), 18);  // Ouster's gen-1 default stagger at 1024 columns
  EXPECT_EQ(p.shift_of_row(2), 6);
  // shift*360/W - azimuth, averaged: the destaggered image's common offset.
  EXPECT_NEAR(p.beam_azimuth_offset_deg, 3.164, 1e-3);
  EXPECT_NEAR(p.origin_offset_m, 0.012163, 1e-6);
  EXPECT_NEAR(p.sensor_z_m, 0.03618, 1e-6);
  EXPECT_EQ(resolve_profile(dir / "os1.json", 2).row_stride, 4);
  // Bad metadata names the file and the field.
  write_bytes(dir / "bad.json", R"({"beam_altitude_angles": [1, 2], "beam_azimuth_angles": [0], "lidar_mode": "1024x10"})");
  expect_error([&] { load_profile(dir / "bad.json"); }, dir / "bad.json", "beam_azimuth_angles");
  write_bytes(dir / "up.json", R"({"beam_altitude_angles": [1, 2], "beam_azimuth_angles": [0, 0], "lidar_mode": "1024x10"})");
  expect_error([&] { load_profile(dir / "up.json"); }, dir / "up.json", "must decrease");
}

TEST(SensorProfiles, OusterRingCloudProjectsBackToItsImage) {
  // A decoder's cloud: the returns only, destaggered, ring = beam (0 = top).
  // Rows come from the ring field, columns from inverting the Ouster model.
  for (const char* name : {"os1-64", "durlar"}) {
    const SensorProfile p = builtin_profile(name);
    RangeImage img(p.rows, p.cols);
    for (int v = 0; v < p.rows; ++v)
      for (int u = 0; u < p.cols; ++u)
        img.at(v, u) = (u * 7 + v) % 11 == 0 ? 0.f : 0.5f + float((u * 13 + v * 5) % 400) / 10.f;
    const PointCloud all = unproject(img, p);
    PointCloud returns;
    for (size_t i = 0; i < all.size(); ++i) {  // point v*W + m is pixel (v, m + shift)
      const int v = int(i / size_t(p.cols)), u = (int(i % size_t(p.cols)) + p.shift_of_row(v)) % p.cols;
      if (img.at(v, u) == 0.f) continue;
      returns.points.push_back(all.points[i]);
      returns.ring.push_back(v);
    }
    ProjectOptions o;
    o.row_source = RowSource::Ring;
    ProjectStats st;
    const RangeImage back = project(returns, p, o, &st);
    EXPECT_EQ(st.rows_from, RowSource::Ring);
    EXPECT_EQ(st.overwritten, 0u) << name;
    size_t wrong = 0;
    for (size_t i = 0; i < img.size(); ++i) wrong += std::fabs(back.range[i] - img.range[i]) > 1e-3f * (1 + img.range[i]);
    EXPECT_EQ(wrong, 0u) << name;
  }
}

TEST(SensorProfiles, CustomJsonStatesItsRowSource) {
  Scratch dir;
  write_bytes(dir / "r.json",
              R"({"rows": 4, "cols": 64, "max_range": 50, "elevation_table": [3, 1, -2, -7], "row_source": "ring", "ring0": "top"})");
  const SensorProfile p = load_profile(dir / "r.json");
  EXPECT_EQ(p.row_source, RowSource::Ring);
  EXPECT_TRUE(p.ring0_is_top);
  EXPECT_EQ(p.full_row_of_ring(1), 1);
  write_bytes(dir / "bad.json", R"({"rows": 2, "cols": 8, "max_range": 5, "fov_up": 1, "fov_down": -1, "row_source": "order"})");
  expect_error([&] { load_profile(dir / "bad.json"); }, dir / "bad.json", "'row_source' must be 'elevation' or 'ring'");
  write_bytes(dir / "plain.json", R"({"rows": 2, "cols": 8, "max_range": 5, "fov_up": 1, "fov_down": -1})");
  EXPECT_EQ(load_profile(dir / "plain.json").row_source, RowSource::Elevation);
}
