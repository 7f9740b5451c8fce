// `tulip realism` end to end through the built binary, on inputs it writes itself.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "lidar/scan_io.h"
#include "tests/support/cli.h"
#include "util/atomic_file.h"
#include "tests/support/scratch.h"

using tulip::testing::CliRun;
using tulip::testing::tulip_cli;

namespace fs = std::filesystem;
using namespace tulip;

namespace {

class CliRealism : public ::testing::Test {
 protected:
  fs::path tmp;
  void SetUp() override {
    ASSERT_TRUE(fs::exists(TULIP_BINARY)) << "build tulip_cli first: " << TULIP_BINARY;
    tmp = tulip::testing::fresh_path("cli_realism");
    fs::remove_all(tmp);
    fs::create_directories(tmp / "real");
    fs::create_directories(tmp / "sim" / "train");
    fs::create_directories(tmp / "sim" / "val");
  }
  void TearDown() override { fs::remove_all(tmp); }
  // A 64 x 1024 image: ground-like ranges growing with the row, `empty` rows without returns.
  static RangeImage image(float scale, int empty) {
    RangeImage img(64, 1024);
    for (int r = 0; r < 64; ++r)
      for (int c = 0; c < 1024; ++c)
        if (r >= empty)
          img.at(r, c) = scale * (4.f + 0.3f * r) + 0.01f * float(c % 5),
                    img.intensity[size_t(r) * 1024 + c] = 0.3f;
    return img;
  }
  std::string str(const fs::path& p) const { return p.string(); }
};

}  // namespace

TEST_F(CliRealism, ComparesFoldersAndWritesTheReport) {
  write_range_image(str(tmp / "real/a.npy"), image(1.f, 3));
  write_range_image(str(tmp / "real/b.npy"), image(1.1f, 3));
  write_range_image(str(tmp / "sim/train/00000000.npy"), image(1.f, 0));
  write_range_image(str(tmp / "sim/val/00000000.npy"), image(1.2f, 0));
  const CliRun r = tulip_cli("realism --real " + str(tmp / "real") + " --sim " + str(tmp / "sim") +
                             " --profile kitti --out " + str(tmp / "out"));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("return fraction"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("summary"), std::string::npos);
  for (const char* f : {"report.json", "report.txt", "realism.png"})
    EXPECT_TRUE(fs::exists(tmp / "out" / f)) << f;
  const auto j = nlohmann::json::parse(read_file(str(tmp / "out/report.json")));
  EXPECT_EQ(j["real_images"], 2);
  EXPECT_EQ(j["sim_images"], 2);
  EXPECT_NEAR(j["stats"][0]["real"].get<double>(), 61.0 / 64, 1e-9);  // three empty rows of 64
  EXPECT_NEAR(j["stats"][0]["sim"].get<double>(), 1.0, 1e-9);
}

TEST_F(CliRealism, FitsTheLasersOfRingOrderedScans) {
  PointCloud c;  // two rings on cones, stored ring by ring from azimuth 0 counter-clockwise
  for (int k = 0; k < 2; ++k)
    for (int j = 0; j < 500; ++j) {
      const float az = (0.5f + 359.f * j / 500) * 3.14159265f / 180.f, xy = 5.f + 0.05f * j;
      c.points.push_back({xy * std::cos(az), xy * std::sin(az),
                          0.2f + xy * std::tan((k ? -5.f : 1.f) * 3.14159265f / 180.f), 0.3f});
    }
  write_scan(str(tmp / "real/000000.bin"), c);
  const CliRun r = tulip_cli("realism --real " + str(tmp / "real") + " --lasers --profile kitti");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("1.000"), std::string::npos) << r.out;   // ring 0's elevation
  EXPECT_NE(r.out.find("-5.000"), std::string::npos) << r.out;  // ring 1's
  EXPECT_NE(r.out.find("0.2000"), std::string::npos) << r.out;  // their origin height
}

TEST_F(CliRealism, BadInputsAndRequests) {
  write_range_image(str(tmp / "real/a.npy"), image(1.f, 3));
  write_range_image(str(tmp / "sim/train/00000000.npy"), image(1.f, 0));
  const std::string real = str(tmp / "real"), sim = str(tmp / "sim");
  const CliRun absent = tulip_cli("realism --real " + str(tmp / "nothing") + " --sim " + sim);
  EXPECT_EQ(absent.code, 1);
  EXPECT_NE(absent.out.find(str(tmp / "nothing")), std::string::npos) << absent.out;
  write_range_image(str(tmp / "sim/val/small.npy"), RangeImage(16, 1024));  // not a kitti full-size image
  const CliRun small = tulip_cli("realism --real " + real + " --sim " + sim);
  EXPECT_EQ(small.code, 1);
  EXPECT_NE(small.out.find("small.npy"), std::string::npos) << small.out;
  EXPECT_EQ(tulip_cli("realism --sim " + sim).code, 2);    // --real missing
  EXPECT_EQ(tulip_cli("realism --real " + real).code, 2);  // --sim missing
  EXPECT_EQ(tulip_cli("realism --real " + real + " --sim " + sim + " --profile nosuch").code, 2);
}
