#include <gtest/gtest.h>

#include <cmath>

#include "data/dataset.h"
#include "helpers.h"
#include "lidar/npy.h"
#include "util/error.h"

using namespace tulip;
using namespace tulip::testing;

namespace {

// The kitti chain (scale by 1/80, no filter) on 8 x 16 images, so files stay tiny.
SensorProfile small_profile() {
  SensorProfile p = builtin_profile("kitti");
  p.rows = p.full_rows = 8;
  p.cols = 16;
  return p;
}

void write_split(const fs::path& root, const std::string& split, const std::vector<std::string>& names, int rows = 8,
                 int cols = 16) {
  for (size_t k = 0; k < names.size(); ++k)
    write_image(root / split / names[k], rows, cols, [&](int r, int c) { return pattern(int(k), r, c); });
}

// Expected network-space value of a stored range (kitti: scale, log1p).
float net(float metres) { return std::log1p(metres * (1.f / 80.f)); }

std::string message_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "(no exception)";
}

}  // namespace

TEST(Dataset, ReferenceLayoutSortedByName) {
  Scratch d;
  write_split(d.path(), "train", {"b.npy", "a.npy", "c.npy"});
  write_split(d.path(), "val", {"z.npy"});
  write_image(d.path() / "train" / "notes.txt", 1, 1, [](int, int) { return 0.f; });  // ignored: not .npy
  DataConfig cfg = data_config(d.str(), small_profile(), 4);
  auto files = list_split(cfg, Split::Train);
  ASSERT_EQ(files.size(), 3u);
  EXPECT_EQ(files[0].name, "a.npy");
  EXPECT_EQ(files[1].name, "b.npy");
  EXPECT_EQ(files[2].name, "c.npy");
  EXPECT_EQ(files[0].high, (d.path() / "train" / "a.npy").string());
  EXPECT_TRUE(files[0].low.empty());
  EXPECT_EQ(list_split(cfg, Split::Val).size(), 1u);
}

TEST(Dataset, DerivedInputIsRowsZeroFTwoF) {
  Scratch d;
  write_split(d.path(), "val", {"a.npy", "b.npy"});
  Dataset ds(data_config(d.str(), small_profile(), 4), Split::Val);
  EXPECT_EQ(ds.size(), 2u);
  EXPECT_EQ(ds.input_rows(), 2);
  EXPECT_EQ(ds.target_rows(), 8);
  EXPECT_EQ(ds.cols(), 16);
  Sample s = ds.eval_sample(1);  // "b.npy", written as frame 1
  ASSERT_EQ(s.target.rows, 8);
  ASSERT_EQ(s.input.rows, 2);
  for (int r = 0; r < 8; ++r)
    for (int c = 0; c < 16; ++c) EXPECT_EQ(s.target.at(r, c), net(pattern(1, r, c)));
  for (int r = 0; r < 2; ++r)
    for (int c = 0; c < 16; ++c) EXPECT_EQ(s.input.at(r, c), net(pattern(1, 4 * r, c)));
}

TEST(Dataset, RangeOnlyFilesAndFrames) {
  Scratch d;
  write_image(d.path() / "val" / "x.npy", 8, 16, [](int r, int c) { return pattern(0, r, c); }, false);
  Dataset ds(data_config(d.str(), small_profile(), 2), Split::Val);
  Frame f = ds.frame(0);
  EXPECT_EQ(f.name, "x.npy");
  EXPECT_EQ(f.path, (d.path() / "val" / "x.npy").string());
  ASSERT_EQ(f.high.rows, 8);
  ASSERT_EQ(f.low.rows, 4);
  EXPECT_EQ(f.high.at(3, 5), pattern(0, 3, 5) * (1.f / 80.f));  // normalized, not logged
  EXPECT_EQ(f.low.at(3, 5), pattern(0, 6, 5) * (1.f / 80.f));
  EXPECT_EQ(f.input.at(3, 5), std::log1p(f.low.at(3, 5)));
}

TEST(Dataset, SeparateLowResRootPairsByName) {
  Scratch hi, lo;
  write_split(hi.path(), "train", {"a.npy", "b.npy"});
  // Low-res files with their own content (value 50 + r): the input must come from them.
  for (std::string n : {"b.npy", "a.npy"})
    write_image(lo.path() / "train" / n, 2, 16, [](int r, int) { return 50.f + r; });
  DataConfig cfg = data_config(hi.str(), small_profile(), 4);
  cfg.low_root = lo.str();
  Dataset ds(cfg, Split::Train);
  ASSERT_EQ(ds.size(), 2u);
  EXPECT_EQ(ds.files()[1].low, (lo.path() / "train" / "b.npy").string());
  Sample s = ds.eval_sample(0);
  EXPECT_EQ(s.input.at(1, 3), net(51.f));
  EXPECT_EQ(s.target.at(1, 3), net(pattern(0, 1, 3)));
}

TEST(Dataset, UnpairedSetsListTheNames) {
  Scratch hi, lo;
  write_split(hi.path(), "train", {"a.npy", "b.npy", "c.npy"});
  write_split(lo.path(), "train", {"a.npy", "c.npy", "d.npy"}, 2, 16);
  DataConfig cfg = data_config(hi.str(), small_profile(), 4);
  cfg.low_root = lo.str();
  std::string m = message_of([&] { list_split(cfg, Split::Train); });
  EXPECT_NE(m.find("do not pair by name"), std::string::npos) << m;
  EXPECT_NE(m.find("only in the high-res set (1): b.npy"), std::string::npos) << m;
  EXPECT_NE(m.find("only in the low-res set (1): d.npy"), std::string::npos) << m;
  EXPECT_NE(m.find(hi.str()), std::string::npos) << m;
  EXPECT_NE(m.find(lo.str()), std::string::npos) << m;
  EXPECT_THROW(list_split(cfg, Split::Train), DataError);
}

TEST(Dataset, ManyUnpairedNamesAreCounted) {
  Scratch hi, lo;
  std::vector<std::string> names;
  for (int i = 0; i < 13; ++i) names.push_back("f" + std::to_string(10 + i) + ".npy");
  write_split(hi.path(), "val", names);
  write_split(lo.path(), "val", {"other.npy"}, 2, 16);
  DataConfig cfg = data_config(hi.str(), small_profile(), 4);
  cfg.low_root = lo.str();
  std::string m = message_of([&] { list_split(cfg, Split::Val); });
  EXPECT_NE(m.find("only in the high-res set (13): f10.npy, f11.npy"), std::string::npos) << m;
  EXPECT_NE(m.find("and 3 more"), std::string::npos) << m;
  EXPECT_NE(m.find("only in the low-res set (1): other.npy"), std::string::npos) << m;
}

TEST(Dataset, MissingAndEmptyFolders) {
  Scratch d;
  SensorProfile p = small_profile();
  std::string missing = (d.path() / "nope").string();
  std::string m = message_of([&] { Dataset(data_config(missing, p, 4), Split::Train); });
  EXPECT_EQ(m, missing + ": no such folder");

  std::string m2 = message_of([&] { Dataset(data_config(d.str(), p, 4), Split::Train); });
  EXPECT_NE(m2.find(d.str() + ": not a dataset"), std::string::npos) << m2;

  write_split(d.path(), "val", {"a.npy"});
  std::string m3 = message_of([&] { Dataset(data_config(d.str(), p, 4), Split::Train); });
  EXPECT_EQ(m3, (d.path() / "train").string() + ": no such folder");

  fs::create_directories(d.path() / "train");
  write_image(d.path() / "train" / "readme.npz", 1, 1, [](int, int) { return 0.f; });
  std::string m4 = message_of([&] { Dataset(data_config(d.str(), p, 4), Split::Train); });
  EXPECT_EQ(m4, (d.path() / "train").string() + ": no .npy files");
  EXPECT_THROW(Dataset(data_config(d.str(), p, 4), Split::Train), DataError);
}

TEST(Dataset, WrongShapeNamesFileFoundAndExpected) {
  Scratch d;
  write_split(d.path(), "train", {"a.npy"}, 4, 16);
  std::string m = message_of([&] { Dataset(data_config(d.str(), small_profile(), 4), Split::Train); });
  EXPECT_EQ(m, (d.path() / "train" / "a.npy").string() + ": shape 4 x 16, expected 8 x 16 (high-res kitti)");

  // A bad file later in the split: found when read (or by check_all).
  Scratch e;
  write_split(e.path(), "train", {"a.npy", "b.npy"});
  write_split(e.path(), "train", {"c.npy"}, 8, 12);
  Dataset ds(data_config(e.str(), small_profile(), 4), Split::Train);
  EXPECT_NO_THROW(ds.eval_sample(1));
  std::string m2 = message_of([&] { ds.check_all(); });
  EXPECT_NE(m2.find("c.npy: shape 8 x 12, expected 8 x 16"), std::string::npos) << m2;
  EXPECT_THROW(ds.train_sample(2, 0, 0), DataError);
}

TEST(Dataset, WrongLowResShape) {
  Scratch hi, lo;
  write_split(hi.path(), "train", {"a.npy"});
  write_split(lo.path(), "train", {"a.npy"}, 8, 16);  // high-res files given as the low-res set
  DataConfig cfg = data_config(hi.str(), small_profile(), 4);
  cfg.low_root = lo.str();
  std::string m = message_of([&] { Dataset(cfg, Split::Train); });
  EXPECT_EQ(m, (lo.path() / "train" / "a.npy").string() + ": shape 8 x 16, expected 2 x 16 (low-res kitti, 1/4 of the rows)");
}

TEST(Dataset, BadOptionsAreUsageErrors) {
  Scratch d;
  write_split(d.path(), "train", {"a.npy"});
  DataConfig cfg = data_config(d.str(), small_profile(), 4);
  cfg.transform.crop_width = 17;
  EXPECT_THROW(Dataset(cfg, Split::Train), UsageError);
  cfg.transform.crop_width = 0;
  cfg.transform.factor = 3;
  EXPECT_THROW(Dataset(cfg, Split::Train), UsageError);
}

TEST(Dataset, RollAndCropAreSharedByInputAndTarget) {
  Scratch d;
  write_split(d.path(), "train", {"a.npy", "b.npy", "c.npy"});
  DataConfig cfg = data_config(d.str(), small_profile(), 4);
  cfg.transform.roll = true;
  cfg.transform.crop_width = 8;
  Dataset ds(cfg, Split::Train);
  EXPECT_EQ(ds.cols(), 8);
  int moved = 0;
  for (uint64_t epoch = 0; epoch < 4; ++epoch)
    for (size_t i = 0; i < ds.size(); ++i) {
      Sample s = ds.train_sample(i, 11, epoch);
      ASSERT_EQ(s.target.cols, 8);
      ASSERT_EQ(s.input.cols, 8);
      // Input rows are exactly the target's rows 0 and 4: the same window.
      for (int r = 0; r < 2; ++r)
        for (int c = 0; c < 8; ++c) EXPECT_EQ(s.input.at(r, c), s.target.at(4 * r, c));
      // The target is a circular window of the file: column c holds source column (c0 + c) mod 16.
      int src0 = int(std::lround((std::expm1(s.target.at(0, 0)) * 80.f - pattern(int(i), 0, 0)) / 0.001f));
      src0 = (src0 % 16 + 16) % 16;
      for (int c = 0; c < 8; ++c) EXPECT_EQ(s.target.at(2, c), net(pattern(int(i), 2, (src0 + c) % 16)));
      moved += src0 != 0;
      Sample again = ds.train_sample(i, 11, epoch);
      EXPECT_EQ(again.target.data, s.target.data);
    }
  EXPECT_GT(moved, 6);  // the windows really move
  Sample e = ds.eval_sample(0);  // centred, no roll: columns 4..11
  for (int c = 0; c < 8; ++c) EXPECT_EQ(e.target.at(1, c), net(pattern(0, 1, 4 + c)));
}

TEST(Dataset, CarlaTreeFromFixture) {
  const std::string rimg = std::string(TULIP_FIXTURES) + "/projection/carla_32x2048.rimg";
  NpyArray loaded = read_npy(std::string(TULIP_FIXTURES) + "/projection/carla_32x2048_loaded.npy");
  ASSERT_EQ(loaded.size(), size_t(32) * 2048);
  Scratch d;
  for (std::string p : {"Town02/32_2048/b.rimg", "Town01/32_2048/x.rimg", "Town02/32_2048/a.rimg",
                        "Town07/32_2048/v.rimg", "Town10HD/32_2048/w.rimg"}) {
    fs::create_directories((d.path() / p).parent_path());
    fs::copy_file(rimg, d.path() / p);
  }
  fs::create_directories(d.path() / "Town01" / "8_2048");  // other resolutions are ignored
  DataConfig cfg = data_config(d.str(), builtin_profile("carla", 32, 2048), 4);
  Dataset train(cfg, Split::Train);
  ASSERT_EQ(train.size(), 3u);
  EXPECT_EQ(train.files()[0].name, "Town01/x.rimg");
  EXPECT_EQ(train.files()[1].name, "Town02/a.rimg");
  EXPECT_EQ(train.files()[2].name, "Town02/b.rimg");
  Dataset val(cfg, Split::Val);
  ASSERT_EQ(val.size(), 2u);
  EXPECT_EQ(val.files()[1].name, "Town10HD/w.rimg");

  Frame f = val.frame(0);
  ASSERT_EQ(f.high.rows, 32);
  ASSERT_EQ(f.low.rows, 8);
  for (size_t k = 0; k < loaded.size(); k += 97) {
    float v = loaded.data[k] * (1.f / 80.f);
    if (!(v >= 2.f / 80.f && v <= 1.f)) v = 0.f;
    EXPECT_EQ(f.high.data[k], v) << k;
  }
  EXPECT_EQ(f.low.at(3, 100), f.high.at(12, 100));
}

TEST(Dataset, CarlaErrors) {
  Scratch d;
  fs::create_directories(d.path() / "Town01" / "16_1024");
  fs::create_directories(d.path() / "Town01" / "64_1024");
  DataConfig cfg = data_config(d.str(), builtin_profile("carla", 32, 2048), 4);
  std::string m = message_of([&] { list_split(cfg, Split::Train); });
  EXPECT_EQ(m, (d.path() / "Town01" / "32_2048").string() +
                   ": no such folder (resolution 32_2048 expected; Town01 has: 16_1024, 64_1024)");
  std::string m2 = message_of([&] { list_split(cfg, Split::Val); });
  EXPECT_EQ(m2, d.str() + ": no CARLA town of the val split (Town07, Town10HD)");
  fs::create_directories(d.path() / "Town07" / "32_2048");
  std::string m3 = message_of([&] { list_split(cfg, Split::Val); });
  EXPECT_EQ(m3, (d.path() / "Town07" / "32_2048").string() + ": no .rimg files");
}

TEST(Dataset, KittiFixtureFile) {
  // The reference's own 64 x 1024 x 2 (range, intensity) file, through the kitti chain.
  const std::string src = std::string(TULIP_FIXTURES) + "/projection/kitti_scan_range_intensity_64x1024x2.npy";
  NpyArray raw = read_npy(src);
  ASSERT_EQ(raw.shape, (std::vector<size_t>{64, 1024, 2}));
  Scratch d;
  fs::create_directories(d.path() / "val");
  fs::copy_file(src, d.path() / "val" / "00000000.npy");
  Dataset ds(data_config(d.str(), builtin_profile("kitti"), 4), Split::Val);
  Sample s = ds.eval_sample(0);
  ASSERT_EQ(s.input.rows, 16);
  ASSERT_EQ(s.target.rows, 64);
  ASSERT_EQ(s.target.cols, 1024);
  size_t nonzero = 0;
  for (int r = 0; r < 64; ++r)
    for (int c = 0; c < 1024; ++c) {
      const float metres = raw.data[(size_t(r) * 1024 + c) * 2];
      EXPECT_EQ(s.target.at(r, c), std::log1p(metres * (1.f / 80.f)));
      if (r % 4 == 0) {
        EXPECT_EQ(s.input.at(r / 4, c), s.target.at(r, c));
      }
      nonzero += metres > 0;
    }
  EXPECT_GT(nonzero, 10000u);
}
