// Dataset preparation from raw drives (library level; the CLI is in test_cli_lidar.cpp).
#include <gtest/gtest.h>

#include <filesystem>
#include <set>

#include "lidar/npy.h"
#include "lidar/prepare.h"
#include "lidar/projection.h"
#include "lidar/scan_io.h"
#include "tests/lidar/lidar_test_util.h"

using namespace tulip;
using tulip::testing::expect_error;
using tulip::testing::Scratch;
namespace fs = std::filesystem;

namespace {

const std::string kScan = std::string(TULIP_FIXTURES) + "/projection/kitti_scan.bin";

// raw/<date>/<drive>/velodyne_points/data/%010d.bin; frames alternate between
// the fixture scan and a mirrored copy so that outputs can be told apart.
void make_kitti_tree(const std::string& raw, const std::vector<int>& frames_per_drive) {
  PointCloud mirrored = read_scan(kScan);
  for (Point& p : mirrored.points) p.y = -p.y;
  const std::string mirror_path = raw + "/mirrored.bin";
  fs::create_directories(raw);
  write_scan(mirror_path, mirrored);
  for (size_t d = 0; d < frames_per_drive.size(); ++d) {
    const fs::path data =
        fs::path(raw) / "2011_09_26" / ("2011_09_26_drive_000" + std::to_string(d + 1) + "_sync") / "velodyne_points" / "data";
    fs::create_directories(data);
    for (int f = 0; f < frames_per_drive[d]; ++f) {
      char name[32];
      std::snprintf(name, sizeof name, "%010d.bin", f);
      fs::create_symlink(f % 2 ? mirror_path : kScan, data / name);
    }
  }
}

std::set<std::string> files_in(const std::string& dir) {
  std::set<std::string> s;
  for (auto& e : fs::directory_iterator(dir)) s.insert(e.path().filename().string());
  return s;
}

}  // namespace

TEST(Prepare, SplitQuotaSpreadsFramesOverDrives) {
  const std::vector<size_t> sizes = {100, 10, 1, 50};
  const auto q = split_quota(sizes, 40, 3);
  size_t sum = 0;
  for (size_t d = 0; d < sizes.size(); ++d) {
    EXPECT_GE(q[d], 1u);
    EXPECT_LE(q[d], sizes[d]);
    sum += q[d];
  }
  EXPECT_EQ(sum, 40u);
  EXPECT_GT(q[0], q[3]);  // in proportion to length
  EXPECT_EQ(split_quota(sizes, 1000, 3), sizes);  // more than there is: everything
  const auto few = split_quota(sizes, 2, 3);  // fewer frames than drives: one each from 2 drives
  EXPECT_EQ(few[0] + few[1] + few[2] + few[3], 2u);
  for (size_t x : few) EXPECT_LE(x, 1u);
}

TEST(Prepare, SampleIndicesAreSeededDistinctAndSorted) {
  const auto a = sample_indices(1000, 20, 5), b = sample_indices(1000, 20, 5), c = sample_indices(1000, 20, 6);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  ASSERT_EQ(a.size(), 20u);
  for (size_t i = 1; i < a.size(); ++i) EXPECT_LT(a[i - 1], a[i]);
  EXPECT_LT(a.back(), 1000u);
  EXPECT_EQ(sample_indices(3, 10, 1), (std::vector<size_t>{0, 1, 2}));
}

TEST(Prepare, KittiPlanSplitsDrivesAndSamplesEveryDrive) {
  Scratch dir;
  make_kitti_tree(dir / "raw", {6, 6, 6, 6});
  KittiPrepareOptions o;
  o.num_train = 7;
  o.num_val = 2;
  o.seed = 11;
  const PreparePlan p = plan_kitti(dir / "raw", o);
  EXPECT_EQ(p.train.size(), 7u);
  EXPECT_EQ(p.val.size(), 2u);
  auto drive_of = [](const std::string& f) { return fs::path(f).parent_path().parent_path().parent_path().filename().string(); };
  std::set<std::string> td, vd;
  for (auto& f : p.train) td.insert(drive_of(f));
  for (auto& f : p.val) vd.insert(drive_of(f));
  EXPECT_EQ(td.size(), 3u);  // 4 drives at 7:2 -> 1 val drive, every train drive sampled
  EXPECT_EQ(vd.size(), 1u);
  for (auto& d : vd) EXPECT_EQ(td.count(d), 0u);
  const PreparePlan again = plan_kitti(dir / "raw", o);
  EXPECT_EQ(again.train, p.train);
  EXPECT_EQ(again.val, p.val);
}

TEST(Prepare, KittiDriveLists) {
  Scratch dir;
  make_kitti_tree(dir / "raw", {3, 2, 4});
  tulip::testing::write_bytes(dir / "train.txt", "2011_09_26_drive_0001_sync\n# comment\n2011_09_26/2011_09_26_drive_0003_sync\n");
  tulip::testing::write_bytes(dir / "val.txt", "2011_09_26_drive_0002_sync\n");
  KittiPrepareOptions o;
  o.train_list = dir / "train.txt";
  o.val_list = dir / "val.txt";
  const PreparePlan p = plan_kitti(dir / "raw", o);
  EXPECT_EQ(p.train.size(), 7u);  // all frames: fewer than requested
  EXPECT_EQ(p.val.size(), 2u);
  EXPECT_NE(p.val[0].find("drive_0002"), std::string::npos);
  tulip::testing::write_bytes(dir / "val.txt", "2011_09_26_drive_0009_sync\n");
  expect_error([&] { plan_kitti(dir / "raw", o); }, dir / "val.txt", "drive 2011_09_26_drive_0009_sync is not under");
  expect_error([&] { plan_kitti(dir / "nothing", {}); }, dir / "nothing", "does not exist");
  fs::create_directories(dir / "empty");
  expect_error([&] { plan_kitti(dir / "empty", {}); }, dir / "empty", "no KITTI drives");
}

TEST(Prepare, BuildsTheReferenceLayout) {
  Scratch dir;
  make_kitti_tree(dir / "raw", {3, 3, 3});
  KittiPrepareOptions o;
  o.num_train = 4;
  o.num_val = 2;
  const PreparePlan p = plan_kitti(dir / "raw", o);
  const SensorProfile k = builtin_profile("kitti");
  size_t calls = 0;
  const PrepareResult r = build_dataset(p, k, dir / "ds", 2, false, [&](size_t, size_t total) {
    ++calls;
    EXPECT_EQ(total, 6u);
  });
  EXPECT_EQ(r.frames, 6u);
  EXPECT_EQ(calls, 6u);
  EXPECT_EQ(files_in(dir / "ds"), (std::set<std::string>{"train", "val"}));
  EXPECT_EQ(files_in(dir / "ds/train"), (std::set<std::string>{"00000000.npy", "00000001.npy", "00000002.npy", "00000003.npy"}));
  for (size_t i = 0; i < p.train.size(); ++i) {
    char name[32];
    std::snprintf(name, sizeof name, "/train/%08zu.npy", i);
    const NpyArray a = read_npy(dir / "ds" + name);
    ASSERT_EQ(a.shape, (std::vector<size_t>{64, 1024, 2}));
    const RangeImage want = project(read_scan(p.train[i]), k);
    for (size_t j = 0; j < want.size(); ++j) {
      ASSERT_EQ(a.data[2 * j], want.range[j]);
      ASSERT_EQ(a.data[2 * j + 1], want.intensity[j]);
    }
  }
  // A second run refuses to overwrite without force, and replaces with it.
  expect_error<OutputExists>([&] { build_dataset(p, k, dir / "ds", 2, false); }, dir / "ds/train", "not allowed");
  EXPECT_EQ(build_dataset(p, k, dir / "ds", 1, true).frames, 6u);
  EXPECT_EQ(files_in(dir / "ds"), (std::set<std::string>{"train", "val"}));
}

TEST(Prepare, ABadFrameLeavesNoDataset) {
  Scratch dir;
  make_kitti_tree(dir / "raw", {3, 3});
  const std::string bad = dir / "raw/2011_09_26/2011_09_26_drive_0002_sync/velodyne_points/data/0000000001.bin";
  fs::remove(bad);
  tulip::testing::write_bytes(bad, std::string(33, 'x'));
  KittiPrepareOptions o;
  o.num_train = 100;
  o.num_val = 100;
  const PreparePlan p = plan_kitti(dir / "raw", o);
  expect_error([&] { build_dataset(p, builtin_profile("kitti"), dir / "ds", 2, false); }, bad, "not a multiple of 16");
  EXPECT_TRUE(files_in(dir / "ds").empty());  // no train/, val/ or partial folders
}

TEST(Prepare, DurlarUsesTheReferenceDrivesAndFrameSkips) {
  Scratch dir;
  const SensorProfile d = builtin_profile("durlar");
  // One staggered Ouster frame: unproject an image (the inverse of the raw rule).
  RangeImage img(d.rows, d.cols);
  for (size_t i = 0; i < img.size(); ++i) img.range[i] = 2.f + float(i % 300) * 0.1f, img.intensity[i] = float(i % 7);
  fs::create_directories(dir.str());
  write_scan(dir / "frame.bin", unproject(img, d));
  const struct {
    std::string date;
    int frames;
  } drives[] = {{"20210716", 9}, {"20211209", 21}, {"20200101", 5}};
  for (const auto& dr : drives) {
    const fs::path data = fs::path(dir / "raw") / ("DurLAR_" + dr.date) / "ouster_points" / "data";
    fs::create_directories(data);
    for (int f = 0; f < dr.frames; ++f) {
      char name[32];
      std::snprintf(name, sizeof name, "%010d.bin", f);
      fs::create_symlink(dir / "frame.bin", data / name);
    }
  }
  std::vector<std::string> warnings;
  const PreparePlan p = plan_durlar(dir / "raw", [&](const std::string& w) { warnings.push_back(w); });
  ASSERT_EQ(p.train.size(), 3u);  // frames 0, 4, 8 of 20210716
  EXPECT_NE(p.train[2].find("0000000008.bin"), std::string::npos);
  ASSERT_EQ(p.val.size(), 3u);  // frames 0, 10, 20 of 20211209
  EXPECT_NE(p.val[1].find("DurLAR_20211209/ouster_points/data/0000000010.bin"), std::string::npos);
  EXPECT_EQ(warnings.size(), 3u);  // 20211012, 20211208, 20210901 absent
  build_dataset(p, d, dir / "ds", 2, false);
  const RangeImage back = read_range_image(dir / "ds/val/00000002.npy");
  ASSERT_EQ(back.rows, 128);
  ASSERT_EQ(back.cols, 2048);
  for (size_t i = 0; i < img.size(); ++i) {
    ASSERT_NEAR(back.range[i], img.range[i], 1e-4f * img.range[i]) << i;
    ASSERT_EQ(back.intensity[i], img.intensity[i]);
  }
  expect_error([&] { plan_durlar(dir / "ds"); }, dir / "ds", "no DurLAR train frames");
}

TEST(Prepare, AFolderOfScansSplitsEveryNthToVal) {
  Scratch dir;
  make_kitti_tree(dir / "raw", {2});
  const fs::path raw = dir / "raw";
  // Other formats and a subfolder: a user's recordings as they come.
  write_scan(dir / "raw/a.pcd", read_scan(kScan));
  fs::create_directories(raw / "z");
  write_scan(dir / "raw/z/b.ply", read_scan(dir / "raw/mirrored.bin"));
  const PreparePlan p = plan_scans(raw.string(), 2);
  // Sorted: 2011_09_26/.../0000000000.bin, .../0000000001.bin, a.pcd, mirrored.bin, z/b.ply
  ASSERT_EQ(p.train.size() + p.val.size(), 5u);
  ASSERT_EQ(p.val.size(), 2u);
  EXPECT_EQ(fs::path(p.val[0]).filename(), "0000000001.bin");
  EXPECT_EQ(fs::path(p.val[1]).filename(), "mirrored.bin");
  EXPECT_EQ(fs::path(p.train[1]).filename(), "a.pcd");
  const SensorProfile k = builtin_profile("kitti");
  EXPECT_EQ(build_dataset(p, k, dir / "ds", 2, false).frames, 5u);
  EXPECT_EQ(files_in(dir / "ds/val"), (std::set<std::string>{"00000000.npy", "00000001.npy"}));
  const NpyArray a = read_npy(dir / "ds/train/00000002.npy");  // z/b.ply
  const RangeImage want = project(read_scan(p.train[2]), k);
  ASSERT_EQ(a.shape, (std::vector<size_t>{64, 1024, 2}));
  for (size_t j = 0; j < want.size(); ++j) ASSERT_EQ(a.data[2 * j], want.range[j]);
  // No val split.
  EXPECT_TRUE(plan_scans(raw.string(), 0).val.empty());
  EXPECT_EQ(plan_scans(raw.string(), 0).train.size(), 5u);
  // One scan and every scan to val leaves nothing to train on.
  Scratch one;
  fs::create_directories(one / "s");
  write_scan(one / "s/x.bin", read_scan(kScan));
  expect_error<UsageError>([&] { plan_scans(one / "s", 1); }, one / "s", "none for training");
  // A range image is not a scan.
  const std::vector<float> img(8 * 16 * 2, 1.f);
  write_npy(one / "s/image.npy", img.data(), {8, 16, 2});
  expect_error([&] { plan_scans(one / "s", 0); }, one / "s/image.npy", "range image");
  // An empty folder, a missing one.
  fs::create_directories(one / "empty");
  expect_error([&] { plan_scans(one / "empty", 0); }, one / "empty", "no scans");
  expect_error([&] { plan_scans(one / "missing", 0); }, one / "missing", "does not exist");
}

TEST(Prepare, AFolderOfRawBinsWithAnotherLayout) {
  Scratch dir;
  PointCloud scan = read_scan(kScan);
  scan.points.pop_back();  // 119,999 records of 20 bytes: a multiple of neither 16 nor 24
  scan.ring.assign(scan.size(), 0);
  for (size_t i = 0; i < scan.size(); ++i) scan.ring[i] = int(i % 64);
  WriteOptions w;
  w.bin_fields = "xyzir";
  fs::create_directories(dir / "raw");
  write_scan(dir / "raw/0.bin", scan, w);
  write_scan(dir / "raw/1.bin", scan, w);
  const PreparePlan p = plan_scans(dir / "raw", 2, ReadOptions{"xyzir"});
  EXPECT_EQ(build_dataset(p, builtin_profile("kitti"), dir / "ds", 1, false).frames, 2u);
  const NpyArray a = read_npy(dir / "ds/val/00000000.npy");
  PointCloud plain = scan;
  plain.ring.clear();
  const RangeImage want = project(plain, builtin_profile("kitti"));
  for (size_t j = 0; j < want.size(); ++j) ASSERT_EQ(a.data[2 * j], want.range[j]);
  // Read as KITTI's four floats: the size check refuses it, nothing is written.
  const PreparePlan wrong = plan_scans(dir / "raw", 2, ReadOptions{"xyzi"});
  expect_error([&] { build_dataset(wrong, builtin_profile("kitti"), dir / "ds2", 1, false); }, dir / "raw/",
               "multiple of 16");
  EXPECT_FALSE(fs::exists(dir / "ds2/train"));
}
