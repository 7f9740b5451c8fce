// Sensor profiles: builtin facts, custom JSON profiles, errors.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "lidar/profile.h"
#include "tests/lidar/lidar_test_util.h"

using namespace tulip;
using tulip::testing::expect_error;
using tulip::testing::Scratch;
using tulip::testing::write_bytes;

TEST(Profile, BuiltinFacts) {
  const SensorProfile k = builtin_profile("kitti");
  EXPECT_EQ(k.rows, 64);
  EXPECT_EQ(k.cols, 1024);
  EXPECT_EQ(k.max_range, 80.f);
  EXPECT_FLOAT_EQ(k.valid_min, 2.f / 80.f);
  EXPECT_FLOAT_EQ(k.elevation_of_row(0), -24.8f);  // row 0 lowest
  EXPECT_NEAR(k.elevation_of_row(63), 2.f, 1e-5);
  const SensorProfile d = builtin_profile("durlar");
  EXPECT_EQ(d.rows, 128);
  EXPECT_EQ(d.cols, 2048);
  EXPECT_EQ(d.max_range, 120.f);
  EXPECT_FLOAT_EQ(d.valid_min, 0.3f / 120.f);
  EXPECT_EQ(d.mc_threshold, 0.0005f);
  EXPECT_FLOAT_EQ(d.elevation_of_row(0), 21.42f);  // row 0 top
  EXPECT_FLOAT_EQ(d.elevation_of_row(127), -21.22f);
  EXPECT_EQ(d.shift_of_row(0), 48);
  EXPECT_EQ(d.shift_of_row(3), 0);
  const SensorProfile c = builtin_profile("carla", 32, 1024);
  EXPECT_EQ(c.rows, 32);
  EXPECT_EQ(c.elevation_of_row(0), -15.f);
  EXPECT_EQ(c.elevation_of_row(31), 15.f);
  EXPECT_EQ(builtin_profile("carla").rows, 128);
  EXPECT_EQ(builtin_profile("carla").cols, 2048);
}

TEST(Profile, EmbeddedDurlarTablesMatchTheSensorMetadata) {
  const auto j = nlohmann::json::parse(read_file(std::string(TULIP_FIXTURES) + "/profiles/durlar_os1_128.json"));
  const auto el = j["elevation_deg_per_row"].get<std::vector<float>>();
  const auto sh = j["pixel_shift_per_row"].get<std::vector<int>>();
  EXPECT_EQ(durlar_elevation_table(), el);
  EXPECT_EQ(durlar_pixel_shift(), sh);
  const SensorProfile d = builtin_profile("durlar");
  EXPECT_FLOAT_EQ(d.beam_azimuth_offset_deg, j["beam_azimuth_angle_off_deg"].get<float>());
  EXPECT_FLOAT_EQ(d.origin_offset_m, j["origin_offset_m"].get<float>());
  EXPECT_FLOAT_EQ(d.sensor_z_m, j["lidar_to_sensor_z_offset_m"].get<float>());
}

TEST(Profile, DownsampledKeepsEveryFthRow) {
  const SensorProfile d = builtin_profile("durlar");
  const SensorProfile lo = d.downsampled(4);
  EXPECT_EQ(lo.rows, 32);
  EXPECT_EQ(lo.full_rows, 128);
  for (int r = 0; r < 32; ++r) {
    EXPECT_EQ(lo.elevation_of_row(r), d.elevation_of_row(4 * r));
    EXPECT_EQ(lo.shift_of_row(r), d.shift_of_row(4 * r));
  }
  EXPECT_EQ(lo.downsampled(2).row_stride, 8);
  EXPECT_EQ(builtin_profile("durlar", 32).row_stride, 4);
  EXPECT_THROW(d.downsampled(3), UsageError);
}

TEST(Profile, BuiltinErrorsNameTheAllowedValues) {
  expect_error<UsageError>([] { builtin_profile("velodyne"); }, "velodyne", "kitti, hdl64, durlar, carla, vlp16");
  expect_error<UsageError>([] { builtin_profile("carla", 48); }, "carla", "16, 32, 64, 128 or 256");
  expect_error<UsageError>([] { builtin_profile("carla", 64, 1000); }, "carla", "1024, 2048 or 4096");
  expect_error<UsageError>([] { builtin_profile("kitti", 64, 2048); }, "kitti", "1024 columns");
  expect_error<UsageError>([] { builtin_profile("kitti", 48); }, "kitti", "not 48");
}

TEST(Profile, CustomJsonProfiles) {
  Scratch dir;
  write_bytes(dir / "fov.json",
              R"({"name": "vlp32", "rows": 32, "cols": 1800, "max_range": 100, "min_range": 1, "fov_up": 15, "fov_down": -25})");
  const SensorProfile p = resolve_profile(dir / "fov.json");
  EXPECT_EQ(p.name, "vlp32");
  EXPECT_EQ(p.model, BeamModel::Uniform);
  EXPECT_EQ(p.rows, 32);
  EXPECT_EQ(p.cols, 1800);
  EXPECT_EQ(p.max_range, 100.f);
  EXPECT_FLOAT_EQ(p.valid_min, 0.01f);
  EXPECT_EQ(p.elevation_of_row(0), 15.f);  // row 0 top
  EXPECT_EQ(p.elevation_of_row(31), -25.f);
  EXPECT_EQ(resolve_profile(dir / "fov.json", 8).row_stride, 4);

  write_bytes(dir / "elev.txt", "3.0\n1.0\n-2.5\n-7\n");
  write_bytes(dir / "table.json", R"({"rows": 4, "cols": 64, "max_range": 50, "elevation_file": "elev.txt"})");
  const SensorProfile t = load_profile(dir / "table.json");
  EXPECT_EQ(t.elevation_of_row(2), -2.5f);
  write_bytes(dir / "inline.json", R"({"rows": 2, "cols": 64, "max_range": 50, "elevation_table": [1, -1]})");
  EXPECT_EQ(load_profile(dir / "inline.json").elevation_of_row(1), -1.f);
}

TEST(Profile, CustomJsonErrorsNameTheFileAndField) {
  Scratch dir;
  const struct {
    std::string body, what;
  } cases[] = {
      {"{not json", "not valid JSON"},
      {R"({"cols": 10, "max_range": 5, "fov_up": 1, "fov_down": -1})", "no 'rows' field"},
      {R"({"rows": 2.5, "cols": 10, "max_range": 5, "fov_up": 1, "fov_down": -1})", "'rows' must be a positive integer"},
      {R"({"rows": 2, "cols": 10, "max_range": "far", "fov_up": 1, "fov_down": -1})", "'max_range' must be a number"},
      {R"({"rows": 2, "cols": 10, "max_range": 5, "fov_up": -1, "fov_down": 1})", "fov_up > fov_down"},
      {R"({"rows": 2, "cols": 10, "max_range": 5, "min_range": 9, "fov_up": 1, "fov_down": -1})", "'min_range'"},
      {R"({"rows": 3, "cols": 10, "max_range": 5, "elevation_table": [1, 0]})", "2 entries for 3 rows"},
      {R"({"rows": 2, "cols": 10, "max_range": 5, "elevation_table": [0, 1]})", "must decrease"},
      {R"({"rows": 2, "cols": 10, "max_range": 5})", "no 'fov_up' field"},
  };
  for (const auto& c : cases) {
    write_bytes(dir / "p.json", c.body);
    expect_error([&] { load_profile(dir / "p.json"); }, dir / "p.json", c.what);
  }
  write_bytes(dir / "p.json", R"({"rows": 2, "cols": 10, "max_range": 5, "elevation_file": "nope.txt"})");
  expect_error([&] { load_profile(dir / "p.json"); }, dir / "nope.txt", "cannot open");
}
