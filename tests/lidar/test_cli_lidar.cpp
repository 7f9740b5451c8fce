// `tulip convert` and `tulip prepare` through the binary: exit codes,
// messages, outputs (and none on failure).
#include <gtest/gtest.h>

#include "tests/support/cli.h"
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <set>

#include "lidar/npy.h"
#include "lidar/projection.h"
#include "lidar/scan_io.h"
#include "tests/lidar/lidar_test_util.h"
#include "util/progress.h"  // strprintf

using tulip::testing::CliRun;
using tulip::testing::tulip_cli;

using namespace tulip;
using tulip::testing::Scratch;
namespace fs = std::filesystem;

namespace {

const std::string kDir = std::string(TULIP_FIXTURES) + "/projection/";


void expect_failure(const CliRun& r, int code, const std::string& names, const std::string& what) {
  EXPECT_EQ(r.code, code) << r.out;
  EXPECT_NE(r.out.find(names), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(what), std::string::npos) << r.out;
}

}  // namespace

TEST(CliConvert, ScanFormatsRoundTrip) {
  Scratch dir;
  const std::string bin = kDir + "kitti_scan.bin";
  ASSERT_EQ(tulip_cli("convert " + bin + " " + (dir / "a.pcd")).code, 0);
  ASSERT_EQ(tulip_cli("convert " + (dir / "a.pcd") + " " + (dir / "a.ply") + " --ascii").code, 0);
  ASSERT_EQ(tulip_cli("convert " + (dir / "a.ply") + " " + (dir / "a.npy")).code, 0);
  const CliRun r = tulip_cli("convert " + (dir / "a.npy") + " " + (dir / "b.bin"));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("120000 points"), std::string::npos) << r.out;
  EXPECT_TRUE(read_file(dir / "b.bin") == read_file(bin));
  EXPECT_EQ(read_npy(dir / "a.npy").shape, (std::vector<size_t>{120000, 4}));
  // --input / --out, as the other commands spell them, are the positionals.
  ASSERT_EQ(tulip_cli("convert --input " + bin + " --out " + (dir / "c.pcd")).code, 0);
  EXPECT_TRUE(read_file(dir / "c.pcd") == read_file(dir / "a.pcd"));
}

TEST(CliConvert, ScanToRangeImageAndBack) {
  Scratch dir;
  const CliRun r = tulip_cli("convert " + kDir + "kitti_scan.bin " + (dir / "img.npy") + " --profile kitti");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("120000 points"), std::string::npos) << r.out;
  const NpyArray a = read_npy(dir / "img.npy"), ref = read_npy(kDir + "kitti_scan_range_intensity_64x1024x2.npy");
  ASSERT_EQ(a.shape, ref.shape);
  for (size_t i = 0; i < a.size(); ++i) ASSERT_NEAR(a.data[i], ref.data[i], 1e-5f);

  ASSERT_EQ(tulip_cli("convert " + (dir / "img.npy") + " " + (dir / "pts.ply") + " --profile kitti").code, 0);
  const PointCloud pts = read_scan(dir / "pts.ply");
  const SensorProfile k = builtin_profile("kitti");
  const PointCloud want = unproject(read_range_image(dir / "img.npy"), k);
  ASSERT_EQ(pts.size(), 65536u);
  for (size_t i = 0; i < pts.size(); i += 97) ASSERT_EQ(pts.points[i].x, want.points[i].x);

  // A normalized 16-row image unprojects on the low-res beams of kitti.
  ASSERT_EQ(tulip_cli("convert " + kDir + "carla_32x2048.rimg " + (dir / "c.npy")).code, 0);
  EXPECT_EQ(read_npy(dir / "c.npy").shape, (std::vector<size_t>{32, 2048, 2}));
  const CliRun n = tulip_cli("convert " + kDir + "kitti_image_64x1024.npy " + (dir / "n.bin") + " --profile kitti --normalized");
  ASSERT_EQ(n.code, 0) << n.out;
  EXPECT_EQ(read_scan(dir / "n.bin").size(), 65536u);
}

TEST(CliConvert, BadInputGivesExitCodeMessageAndNoOutput) {
  Scratch dir;
  tulip::testing::write_bytes(dir / "t.bin", std::string(20, '\0'));
  expect_failure(tulip_cli("convert " + (dir / "t.bin") + " " + (dir / "o.pcd")), 1, dir / "t.bin", "multiple of 16");
  expect_failure(tulip_cli("convert " + (dir / "none.bin") + " " + (dir / "o.pcd")), 1, dir / "none.bin", "cannot open");
  expect_failure(tulip_cli("convert " + kDir + "kitti_scan.bin " + (dir / "o.las")), 2, dir / "o.las", "unknown output format");
  expect_failure(tulip_cli("convert " + kDir + "kitti_scan.bin " + (dir / "o.npy") + " --profile hdl"), 2, "hdl",
                 "unknown profile");
  expect_failure(tulip_cli("convert " + kDir + "carla_image_32x2048.npy " + (dir / "o.ply") + " --profile kitti"), 1,
                 "carla_image_32x2048.npy", "does not fit profile kitti");
  expect_failure(tulip_cli("convert " + kDir + "carla_image_32x2048.npy " + (dir / "o.ply")), 2,
                 "carla_image_32x2048.npy", "--profile is needed");
  expect_failure(tulip_cli("convert " + kDir + "kitti_scan.bin " + (dir / "o.npy") + " --profile durlar"), 1,
                 "kitti_scan.bin", "needs 262144 points");
  expect_failure(tulip_cli("convert " + kDir + "kitti_scan.bin " + (dir / "no/dir/o.pcd")), 1, dir / "no/dir/o.pcd",
                 "its folder " + (dir / "no/dir") + " does not exist");
  tulip::testing::write_bytes(dir / "file", "x");
  expect_failure(tulip_cli("convert " + kDir + "kitti_scan.bin " + (dir / "file/o.pcd")), 1, dir / "file/o.pcd",
                 (dir / "file") + " is not a folder");
  fs::remove(dir / "file");
  EXPECT_EQ(tulip_cli("convert").code, 2);
  EXPECT_EQ(dir.count(), 1u);  // only the input we made
  const CliRun h = tulip_cli("convert --help");
  EXPECT_EQ(h.code, 0);
  EXPECT_NE(h.out.find("--profile"), std::string::npos);
}

// A folder of scans: each file as the single-file convert makes it, under
// its stem (whole name where stems repeat); a bad file named and skipped;
// nothing else in the output folder.
TEST(CliConvert, AFolderFileByFile) {
  Scratch in, out;
  const std::string bin = kDir + "kitti_scan.bin";
  fs::copy_file(bin, in / "a.bin");
  ASSERT_EQ(tulip_cli("convert " + bin + " " + (in / "b.pcd")).code, 0);
  fs::copy_file(bin, in / "b.bin");  // b.bin and b.pcd share a stem
  write_atomic(in / "c.bin", std::string("12345"));  // not a multiple of 16 bytes
  write_atomic(in / "notes.txt", std::string("ignored"));
  CliRun r = tulip_cli("convert " + in.str() + " " + (out / "pcds") + " --format pcd");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find(in / "c.bin"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("converted 3 of 4 files"), std::string::npos) << r.out;
  EXPECT_EQ(tulip::testing::names_in(out.path() / "pcds"), (std::set<std::string>{"a.pcd", "b.bin.pcd", "b.pcd.pcd"}));
  ASSERT_EQ(tulip_cli("convert " + bin + " " + (out / "one.pcd")).code, 0);
  for (const char* f : {"pcds/a.pcd", "pcds/b.bin.pcd", "pcds/b.pcd.pcd"}) EXPECT_EQ(read_file(out / f), read_file(out / "one.pcd")) << f;
  // Range images with --profile, as single files give them.
  fs::remove(in / "c.bin");
  r = tulip_cli("convert " + in.str() + " " + (out / "imgs") + " --format npy --profile kitti");
  ASSERT_EQ(r.code, 0) << r.out;
  ASSERT_EQ(tulip_cli("convert " + bin + " " + (out / "one.npy") + " --profile kitti").code, 0);
  EXPECT_EQ(read_file(out / "imgs/a.npy"), read_file(out / "one.npy"));
  // Usage errors before any work: a file as the output, the input folder itself, a format.
  expect_failure(tulip_cli("convert " + in.str() + " " + (out / "one.pcd") + " --format pcd"), 2, out / "one.pcd",
                 "is a file");
  expect_failure(tulip_cli("convert " + in.str() + " " + in.str() + " --format pcd"), 2, in.str(), "must differ");
  expect_failure(tulip_cli("convert " + in.str() + " " + (out / "x") + " --format xyz"), 2, "xyz", "--format");
  EXPECT_FALSE(fs::exists(out / "x"));
}

// SIGINT while a folder is converted: exit 130, the files converted so far
// (the first ones, each whole), no hidden folder.
TEST(CliConvert, AFolderStoppedBySigintKeepsTheFinishedFiles) {
  Scratch in, out;
  for (int i = 0; i < 3000; ++i) fs::create_hard_link(kDir + "kitti_scan.bin", in / strprintf("s%04d.bin", i));
  const fs::path pcds = out.path() / "pcds";
  const pid_t pid = tulip::testing::spawn_tulip({"convert", in.str(), pcds.string(), "--format", "pcd"}, out / "log.txt");
  auto converted = [&] {
    std::error_code ec;
    return fs::is_directory(pcds, ec) ? tulip::testing::names_in(pcds).size() : size_t(0);
  };
  for (int k = 0; k < 3000 && converted() < 2; ++k) ::usleep(10000);  // the hidden folder and a file
  ::kill(pid, SIGINT);
  EXPECT_EQ(tulip::testing::wait_exit(pid), 130) << read_file(out / "log.txt");
  EXPECT_NE(read_file(out / "log.txt").find("stopped: the files converted so far are in " + pcds.string()),
            std::string::npos)
      << read_file(out / "log.txt");
  const std::set<std::string> names = tulip::testing::names_in(pcds);
  ASSERT_FALSE(names.empty());
  EXPECT_LT(names.size(), 3000u);
  size_t i = 0;
  for (const std::string& n : names) EXPECT_EQ(n, strprintf("s%04zu.pcd", i++));
  EXPECT_EQ(read_file((pcds / *names.rbegin()).string()), read_file((pcds / "s0000.pcd").string()));
}

TEST(CliPrepare, KittiAndDurlar) {
  Scratch dir;
  for (int d = 1; d <= 3; ++d) {
    const fs::path data = fs::path(dir / "raw") / ("drive_" + std::to_string(d)) / "velodyne_points" / "data";
    fs::create_directories(data);
    for (int f = 0; f < 4; ++f) fs::create_symlink(kDir + "kitti_scan.bin", data / ("000000000" + std::to_string(f) + ".bin"));
  }
  const CliRun r = tulip_cli("prepare kitti --raw " + (dir / "raw") + " --out " + (dir / "ds") +
                          " --num-train 5 --num-val 2 --seed 3 -j 2");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("frames/s"), std::string::npos) << r.out;
  EXPECT_TRUE(fs::exists(dir / "ds/train/00000004.npy"));
  EXPECT_FALSE(fs::exists(dir / "ds/train/00000005.npy"));
  EXPECT_TRUE(fs::exists(dir / "ds/val/00000001.npy"));
  EXPECT_EQ(read_npy(dir / "ds/val/00000000.npy").shape, (std::vector<size_t>{64, 1024, 2}));
  expect_failure(tulip_cli("prepare kitti --raw " + (dir / "raw") + " --out " + (dir / "ds")), 2, dir / "ds/train",
                 "--force");
  expect_failure(tulip_cli("prepare kitti --raw " + (dir / "nope") + " --out " + (dir / "ds2")), 1, dir / "nope",
                 "does not exist");
  EXPECT_FALSE(fs::exists(dir / "ds2/train"));
  // DurLAR: a KITTI scan is not an Ouster frame -> error naming it, no dataset.
  const fs::path data = fs::path(dir / "draw") / "DurLAR_20211209" / "ouster_points" / "data";
  fs::create_directories(data);
  fs::create_symlink(kDir + "kitti_scan.bin", data / "0000000000.bin");
  fs::create_directories(fs::path(dir / "draw") / "DurLAR_20210716" / "ouster_points" / "data");
  fs::create_symlink(kDir + "kitti_scan.bin", fs::path(dir / "draw") / "DurLAR_20210716/ouster_points/data/0.bin");
  expect_failure(tulip_cli("prepare durlar --raw " + (dir / "draw") + " --out " + (dir / "dd")), 1, "0.bin",
                 "needs 262144 points");
  EXPECT_FALSE(fs::exists(dir / "dd/train"));
  EXPECT_EQ(tulip_cli("prepare --help").code, 0);
}
