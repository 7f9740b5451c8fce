// simulate_dataset / simulate_split: the reference layout, determinism,
// disjoint splits, point-cloud formats, and refusals that leave no files.
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <set>

#include "lidar/npy.h"
#include "lidar/projection.h"
#include "lidar/scan_io.h"
#include "sim/dataset.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "tests/support/scratch.h"

using namespace tulip;
namespace fs = std::filesystem;

namespace {

fs::path fresh_dir(const std::string& name) {
  fs::path d = tulip::testing::fresh_path("sim_" + name);
  fs::remove_all(d);
  return d;
}

DatasetSpec small_spec(const fs::path& out, const SensorProfile& p) {
  DatasetSpec s;
  s.out_dir = out.string();
  s.profile = p;
  s.scene = default_scene_config(p);
  s.train = 3, s.val = 2, s.seed = 9, s.previews = 2, s.threads = 2;
  return s;
}

}  // namespace

TEST(SimDataset, WritesTheReferenceLayout) {
  const fs::path out = fresh_dir("layout");
  const SensorProfile p = builtin_profile("kitti");
  simulate_dataset(small_spec(out, p));
  for (const char* f : {"train/00000000.npy", "train/00000002.npy", "val/00000001.npy", "previews/train_00000000.png",
                        "previews/train_00000001.png", "dataset.json"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  EXPECT_FALSE(fs::exists(out / "train/00000003.npy"));
  EXPECT_FALSE(fs::exists(out / "previews/train_00000002.png"));
  NpyArray a = read_npy((out / "train/00000001.npy").string());
  ASSERT_EQ(a.shape, (std::vector<size_t>{64, 1024, 2}));
  size_t valid = 0;
  for (size_t i = 0; i < a.size(); i += 2) valid += a.data[i] > 0.f;
  EXPECT_GT(valid, a.size() / 4);
  auto j = nlohmann::json::parse(read_file((out / "dataset.json").string()));
  EXPECT_EQ(j["profile"]["name"], "kitti");
  EXPECT_EQ(j["profile"]["rows"], 64);
  EXPECT_EQ(j["train"], 3);
  EXPECT_EQ(j["val"], 2);
  EXPECT_EQ(j["sim"]["noise_free"], false);
  EXPECT_FLOAT_EQ(j["sim"]["range_noise_m"].get<float>(), 0.007f);
  EXPECT_EQ(j["sim"]["laser_beams"], true);  // kitti: the HDL-64E's own lasers
  // In memory, the same scans.
  std::vector<RangeImage> val = simulate_split(small_spec(out, p), Split::Val);
  ASSERT_EQ(val.size(), 2u);
  NpyArray v1 = read_npy((out / "val/00000001.npy").string());
  for (size_t i = 0; i < val[1].size(); ++i) ASSERT_EQ(v1.data[2 * i], val[1].range[i]) << i;
  fs::remove_all(out);
}

TEST(SimDataset, SameSeedSameBytesAndDisjointSplits) {
  const fs::path a = fresh_dir("det_a"), b = fresh_dir("det_b");
  const SensorProfile p = builtin_profile("kitti");
  DatasetSpec sa = small_spec(a, p), sb = small_spec(b, p);
  sb.threads = 1;
  simulate_dataset(sa);
  simulate_dataset(sb);
  std::set<std::string> contents;
  for (const char* f : {"train/00000000.npy", "train/00000001.npy", "train/00000002.npy", "val/00000000.npy",
                        "val/00000001.npy"}) {
    const std::string x = read_file((a / f).string());
    EXPECT_EQ(x, read_file((b / f).string())) << f;
    contents.insert(x);
  }
  EXPECT_EQ(contents.size(), 5u);  // every scan its own scene
  std::set<uint64_t> seeds;
  for (int i = 0; i < 1000; ++i) seeds.insert(scan_seed(9, Split::Train, i)), seeds.insert(scan_seed(9, Split::Val, i));
  EXPECT_EQ(seeds.size(), 2000u);
  fs::remove_all(a), fs::remove_all(b);
}

TEST(SimDataset, PointCloudFilesProjectBackToTheImages) {
  const fs::path npy = fresh_dir("fmt_npy"), bin = fresh_dir("fmt_bin");
  const SensorProfile p = builtin_profile("carla", 32, 1024);
  DatasetSpec s = small_spec(npy, p);
  s.previews = 0;
  simulate_dataset(s);
  s.out_dir = bin.string(), s.format = "bin";
  simulate_dataset(s);
  ASSERT_TRUE(fs::exists(bin / "val/00000001.bin"));
  const RangeImage want = read_range_image((npy / "val/00000001.npy").string());
  const RangeImage got = project(read_scan((bin / "val/00000001.bin").string()), p);
  size_t valid = 0, wrong = 0;
  for (size_t i = 0; i < want.size(); ++i) {
    if (want.range[i] <= 0.f) continue;
    ++valid;
    wrong += std::fabs(got.range[i] - want.range[i]) > 1e-4f * want.range[i] || got.intensity[i] != want.intensity[i];
  }
  EXPECT_GT(valid, want.size() / 3);
  EXPECT_EQ(wrong, 0u);
  fs::remove_all(npy), fs::remove_all(bin);
}

// kitti point-cloud files hold the lasers' own points, ring by ring as
// KITTI's .bin files, and project() of them is the range image.
TEST(SimDataset, KittiBinFilesAreTheLasersPoints) {
  const fs::path npy = fresh_dir("kitti_npy"), bin = fresh_dir("kitti_bin");
  const SensorProfile p = builtin_profile("kitti");
  DatasetSpec s = small_spec(npy, p);
  s.previews = 0, s.train = 1, s.val = 1;
  simulate_dataset(s);
  s.out_dir = bin.string(), s.format = "bin";
  simulate_dataset(s);
  const RangeImage want = read_range_image((npy / "val/00000000.npy").string());
  const PointCloud cloud = read_scan((bin / "val/00000000.bin").string());
  const RangeImage got = project(cloud, p);
  EXPECT_EQ(got.range, want.range);
  EXPECT_EQ(got.intensity, want.intensity);
  EXPECT_GT(cloud.size(), size_t(p.rows) * p.cols);  // more points than pixels, as a real HDL-64E scan
  fs::remove_all(npy), fs::remove_all(bin);
}

TEST(SimDataset, RefusesBadSpecsWithoutWriting) {
  const fs::path out = fresh_dir("bad");
  const SensorProfile p = builtin_profile("kitti");
  DatasetSpec s = small_spec(out, p);
  s.format = "xyz";
  EXPECT_THROW(simulate_dataset(s), UsageError);
  s.format = "npy", s.train = -1;
  EXPECT_THROW(simulate_dataset(s), UsageError);
  s.train = 0, s.val = 0;
  EXPECT_THROW(simulate_dataset(s), UsageError);
  s.out_dir.clear(), s.train = 1;
  EXPECT_THROW(simulate_dataset(s), UsageError);
  EXPECT_FALSE(fs::exists(out));
  // An existing, non-empty folder is only replaced on request.
  s = small_spec(out, p);
  s.train = 1, s.val = 0, s.previews = 0;
  simulate_dataset(s);
  EXPECT_THROW(simulate_dataset(s), OutputExists);
  s.overwrite = true, s.train = 2;
  simulate_dataset(s);
  EXPECT_TRUE(fs::exists(out / "train/00000001.npy"));
  // A file where the folder should be: a data error naming it.
  const fs::path file = fresh_dir("file");
  write_atomic(file.string(), std::string("x"));
  s.out_dir = file.string();
  try {
    simulate_dataset(s);
    ADD_FAILURE() << "expected DataError";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find(file.string()), std::string::npos) << e.what();
  }
  fs::remove_all(out), fs::remove(file);
}
