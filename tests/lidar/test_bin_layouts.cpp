// Raw .bin scans: KITTI by default, nuScenes for .pcd.bin, explicit field
// strings, and the errors that keep a layout from ever being guessed.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>

#include "lidar/scan_io.h"
#include "tests/support/cli.h"
#include "tests/lidar/lidar_test_util.h"

using tulip::testing::CliRun;
using tulip::testing::tulip_cli;

using namespace tulip;
using tulip::testing::expect_error;
using tulip::testing::Scratch;
using tulip::testing::write_bytes;

namespace {

std::string floats(const std::vector<float>& v) {
  return std::string(reinterpret_cast<const char*>(v.data()), v.size() * 4);
}

PointCloud cloud_with(bool ring, bool time, size_t n = 50) {
  PointCloud c;
  for (size_t k = 0; k < n; ++k) {
    c.points.push_back({float(k) * 0.5f, -float(k), 1.25f, float(k % 7)});
    if (ring) c.ring.push_back(int(k % 32));
    if (time) c.time.push_back(float(k) * 1e-4f);
  }
  return c;
}

}  // namespace

TEST(BinLayouts, KittiByDefaultNuScenesByName) {
  Scratch dir;
  write_bytes(dir / "k.bin", floats({1, 2, 3, 0.5f, 4, 5, 6, 0.25f}));
  const PointCloud k = read_scan(dir / "k.bin");
  ASSERT_EQ(k.size(), 2u);
  EXPECT_TRUE(k.has_intensity);
  EXPECT_FALSE(k.has_ring());
  EXPECT_EQ(k.points[1].intensity, 0.25f);

  for (const char* name : {"n.pcd.bin", "N.PCD.BIN"}) {
    write_bytes(dir / name, floats({1, 2, 3, 200, 31, 4, 5, 6, 7, 0}));
    const PointCloud n = read_scan(dir / name);
    ASSERT_EQ(n.size(), 2u) << name;
    EXPECT_EQ(n.points[0].intensity, 200.f);
    EXPECT_EQ(n.ring, (std::vector<int>{31, 0}));
  }
  EXPECT_EQ(format_from_extension("a/b.pcd.bin"), ScanFormat::Bin);
  EXPECT_EQ(bin_layout("a/b.pcd.bin"), "xyzir");
  EXPECT_EQ(bin_layout("a.pcd/b.bin"), "xyzi");
  EXPECT_EQ(bin_layout("a.pcd.bin", "xyz"), "xyz");
  EXPECT_EQ(bin_layout_name("xyzir"), "nuScenes x y z intensity ring (float32)");
  EXPECT_EQ(bin_layout_name("xyzi"), "KITTI x y z intensity (float32)");
  EXPECT_EQ(bin_layout_name("txyz"), "time x y z (float32)");
}

TEST(BinLayouts, ExplicitFieldsInAnyOrderRoundTrip) {
  Scratch dir;
  for (const char* fields : {"xyz", "xyzi", "xyzir", "xyzirt", "izyx", "txyzr", "zrxy"}) {
    const std::string f = fields;
    const bool ring = f.find('r') != std::string::npos, time = f.find('t') != std::string::npos;
    PointCloud c = cloud_with(ring, time);
    c.has_intensity = f.find('i') != std::string::npos;
    if (!c.has_intensity)
      for (Point& p : c.points) p.intensity = 0;
    WriteOptions wo;
    wo.bin_fields = f;
    write_scan(dir / "a.bin", c, wo);
    EXPECT_EQ(read_file(dir / "a.bin").size(), c.size() * 4 * f.size()) << f;
    const PointCloud back = read_scan(dir / "a.bin", ReadOptions{f});
    ASSERT_EQ(back.size(), c.size()) << f;
    EXPECT_EQ(back.has_intensity, c.has_intensity) << f;
    EXPECT_EQ(back.ring, c.ring) << f;
    EXPECT_EQ(back.time, c.time) << f;
    for (size_t k = 0; k < c.size(); ++k) {
      ASSERT_EQ(back.points[k].x, c.points[k].x) << f;
      ASSERT_EQ(back.points[k].y, c.points[k].y) << f;
      ASSERT_EQ(back.points[k].z, c.points[k].z) << f;
      ASSERT_EQ(back.points[k].intensity, c.points[k].intensity) << f;
    }
  }
  // The order is the file's: "izyx" puts intensity first.
  write_bytes(dir / "o.bin", floats({9, 3, 2, 1}));
  const PointCloud o = read_scan(dir / "o.bin", ReadOptions{"izyx"});
  EXPECT_EQ(o.points[0].x, 1.f);
  EXPECT_EQ(o.points[0].z, 3.f);
  EXPECT_EQ(o.points[0].intensity, 9.f);
  // Other formats ignore bin_fields.
  write_scan(dir / "p.pcd", cloud_with(true, false));
  EXPECT_EQ(read_scan(dir / "p.pcd", ReadOptions{"xyz"}).ring.size(), 50u);
}

TEST(BinLayouts, WritingPicksTheLayoutByName) {
  Scratch dir;
  write_scan(dir / "k.bin", cloud_with(true, true));
  EXPECT_EQ(read_file(dir / "k.bin").size(), 50u * 16u);  // KITTI: rings and times are not written
  write_scan(dir / "n.pcd.bin", cloud_with(true, false));
  EXPECT_EQ(read_file(dir / "n.pcd.bin").size(), 50u * 20u);
  EXPECT_EQ(read_scan(dir / "n.pcd.bin").ring, cloud_with(true, false).ring);
  // No made-up rings or times: a layout that needs them needs a cloud that has them.
  expect_error<UsageError>([&] { write_scan(dir / "x.pcd.bin", cloud_with(false, false)); },
                           dir / "x.pcd.bin", "needs a ring per point and the cloud has none");
  WriteOptions wo;
  wo.bin_fields = "xyzt";
  expect_error<UsageError>([&] { write_scan(dir / "t.bin", cloud_with(true, false), wo); }, dir / "t.bin",
                           "needs a time per point");
  EXPECT_EQ(dir.count(), 2u);  // nothing written by the failures
}

TEST(BinLayouts, BadFieldStringsAreUsageErrors) {
  Scratch dir;
  write_bytes(dir / "a.bin", floats({1, 2, 3, 4}));
  const struct {
    const char* fields;
    const char* what;
  } cases[] = {{"xy", "x, y and z are required"},
               {"xyzq", "unknown letter 'q'"},
               {"xxyz", "letter 'x' appears twice"},
               {"XYZ", "unknown letter 'X'"},
               {"xyz i", "unknown letter ' '"}};
  for (const auto& c : cases) {
    expect_error<UsageError>([&] { read_scan(dir / "a.bin", ReadOptions{c.fields}); }, dir / "a.bin", c.what);
    WriteOptions wo;
    wo.bin_fields = c.fields;
    expect_error<UsageError>([&] { write_scan(dir / "b.bin", cloud_with(true, true), wo); }, dir / "b.bin",
                             c.what);
  }
}

TEST(BinLayouts, SizeMustBeAWholeNumberOfRecords) {
  Scratch dir;
  write_bytes(dir / "k.bin", std::string(20, '\0'));
  expect_error([&] { read_scan(dir / "k.bin"); }, dir / "k.bin",
               "size 20 bytes is not a multiple of 16 (layout KITTI x y z intensity (float32))");
  // 48 bytes would be three KITTI records: a .pcd.bin is still nuScenes.
  write_bytes(dir / "n.pcd.bin", std::string(48, '\0'));
  expect_error([&] { read_scan(dir / "n.pcd.bin"); }, dir / "n.pcd.bin",
               "size 48 bytes is not a multiple of 20 (layout nuScenes x y z intensity ring (float32))");
  expect_error([&] { read_scan(dir / "n.pcd.bin", ReadOptions{"xyzit"}); }, dir / "n.pcd.bin",
               "not a multiple of 20 (layout x y z intensity time (float32))");
  EXPECT_EQ(read_scan(dir / "n.pcd.bin", ReadOptions{"xyzi"}).size(), 3u);  // explicit: the caller's word
  write_bytes(dir / "e.pcd.bin", "");
  expect_error([&] { read_scan(dir / "e.pcd.bin"); }, dir / "e.pcd.bin", "empty point cloud");
}

TEST(BinLayouts, RingsMustBeWholeNonNegativeNumbers) {
  Scratch dir;
  for (float bad : {-1.f, 2.5f, NAN, INFINITY, 70000.f}) {
    write_bytes(dir / "r.pcd.bin", floats({0, 0, 0, 1, 3, 1, 1, 1, 1, bad}));
    expect_error([&] { read_scan(dir / "r.pcd.bin"); }, dir / "r.pcd.bin", "bad ring value");
    expect_error([&] { read_scan(dir / "r.pcd.bin"); }, dir / "r.pcd.bin", "at point 1");
  }
}

// `tulip convert --fields / --compress` through the binary.
TEST(CliConvertLayouts, FieldsAndCompressReachTheFilesAndTheSummary) {
  Scratch dir;
  write_scan(dir / "n.pcd.bin", cloud_with(true, false));
  CliRun r = tulip_cli("convert " + (dir / "n.pcd.bin") + " " + (dir / "n.pcd") + " --compress");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("50 points, nuScenes x y z intensity ring (float32) -> PCD binary_compressed"),
            std::string::npos)
      << r.out;
  EXPECT_NE(read_file(dir / "n.pcd").find("DATA binary_compressed\n"), std::string::npos);
  EXPECT_EQ(read_scan(dir / "n.pcd").ring, cloud_with(true, false).ring);

  r = tulip_cli("convert " + (dir / "n.pcd") + " " + (dir / "o.bin") + " --fields rxyz");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("PCD -> ring x y z (float32)"), std::string::npos) << r.out;
  EXPECT_EQ(read_scan(dir / "o.bin", ReadOptions{"rxyz"}).ring, cloud_with(true, false).ring);

  const struct {
    std::string args, what;
  } bad[] = {
      {(dir / "n.pcd") + " " + (dir / "x.ply") + " --compress", "--compress applies to .pcd output"},
      {(dir / "n.pcd") + " " + (dir / "x.pcd") + " --compress --ascii", "exclude each other"},
      {(dir / "n.pcd") + " " + (dir / "x.ply") + " --fields xyz", "--fields applies to raw .bin files"},
      {(dir / "o.bin") + " " + (dir / "x.pcd") + " --fields xyq", "unknown letter 'q'"},
      {(dir / "n.pcd") + " " + (dir / "x.pcd.bin") + " --fields xyzt", "needs a time per point"}};
  for (const auto& b : bad) {
    r = tulip_cli("convert " + b.args);
    EXPECT_EQ(r.code, 2) << b.args << "\n" << r.out;
    EXPECT_NE(r.out.find(b.what), std::string::npos) << r.out;
  }
  EXPECT_FALSE(std::filesystem::exists(dir / "x.pcd") || std::filesystem::exists(dir / "x.ply") ||
               std::filesystem::exists(dir / "x.pcd.bin"));
}
