// Realism statistics on synthetic images whose statistics are known by construction.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>

#include "eval/realism.h"
#include "lidar/scan_io.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "tests/support/scratch.h"

using namespace tulip;
namespace fs = std::filesystem;

namespace {

// rows x cols, every pixel at `range` (intensity 0.3), rows listed in `empty` without returns.
RangeImage flat(int rows, int cols, float range, std::vector<int> empty = {}) {
  RangeImage img(rows, cols);
  for (size_t i = 0; i < img.size(); ++i) img.range[i] = range, img.intensity[i] = 0.3f;
  for (int r : empty)
    for (int c = 0; c < cols; ++c) img.at(r, c) = 0.f;
  return img;
}

const RealismRow& stat(const RealismReport& r, const std::string& prefix) {
  for (const RealismRow& s : r.stats)
    if (s.name.rfind(prefix, 0) == 0) return s;
  throw std::runtime_error("no statistic " + prefix);
}

fs::path fresh_dir(const std::string& name) {
  const fs::path d = tulip::testing::fresh_path("realism_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

}  // namespace

TEST(Realism, IdenticalSetsAreAtDistanceZero) {
  std::vector<RangeImage> a = {flat(8, 64, 10.f, {1}), flat(8, 64, 20.f, {5})};
  const RealismReport r = compare_realism(a, a);
  for (const RealismRow& s : r.stats) {
    if (std::isfinite(s.distance)) {
      EXPECT_NEAR(s.distance, 0.0, 1e-12) << s.name;
    }
    EXPECT_TRUE(s.real == s.sim || (std::isnan(s.real) && std::isnan(s.sim))) << s.name;
  }
  EXPECT_NEAR(r.summary, 0.0, 1e-12);
  EXPECT_EQ(r.real_images, 2u);
}

TEST(Realism, ReturnFractionsPerRowAndOverall) {
  // Real: rows 0 and 1 empty of 4; simulated: every pixel returns.
  const RealismReport r = compare_realism({flat(4, 32, 10.f, {0, 1})}, {flat(4, 32, 10.f)});
  EXPECT_DOUBLE_EQ(stat(r, "return fraction").real, 0.5);
  EXPECT_DOUBLE_EQ(stat(r, "return fraction").sim, 1.0);
  EXPECT_DOUBLE_EQ(stat(r, "return fraction").distance, 0.5);
  EXPECT_EQ(stat(r, "rows with < 50%").real, 2);
  EXPECT_DOUBLE_EQ(stat(r, "rows with < 50%").distance, 0.5);  // |0 - 1| on two of four rows
  const std::vector<double> f = row_return_fraction(r.real);
  EXPECT_EQ(f, (std::vector<double>{0, 0, 1, 1}));
  EXPECT_TRUE(std::isnan(row_median_range(r.real)[0]));
  EXPECT_NEAR(row_median_range(r.real)[3], 10.0, 0.1);
}

TEST(Realism, RangeHistogramsByWassersteinInMetres) {
  const RealismReport r = compare_realism({flat(4, 32, 10.5f)}, {flat(4, 32, 14.5f)});
  EXPECT_NEAR(stat(r, "mean range").distance, 4.0, 1e-9);  // every return moved by 4 m (two 2 m bins)
  EXPECT_NEAR(stat(r, "per-row median range").distance, 4.0, 0.1);
  EXPECT_NEAR(stat(r, "mean intensity").distance, 0.0, 1e-12);
}

TEST(Realism, JensenShannonOfDisjointAndEqualHistograms) {
  Histogram a = linear_histogram(0, 4, 4), b = a;
  a.add(0.5), b.add(3.5);
  EXPECT_NEAR(jensen_shannon(a, b), 1.0, 1e-12);
  EXPECT_NEAR(jensen_shannon(a, a), 0.0, 1e-12);
  EXPECT_NEAR(wasserstein1(a, b), 3.0, 1e-12);
  Histogram empty = linear_histogram(0, 4, 4);
  EXPECT_TRUE(std::isnan(jensen_shannon(a, empty)));
}

TEST(Realism, RoughnessOfAFlatAndAZigZagSurface) {
  RangeImage smooth = flat(4, 32, 10.f), zigzag = smooth;
  for (int c = 0; c < 32; c += 2)
    for (int r = 0; r < 4; ++r) zigzag.at(r, c) = 10.5f;  // |10.5 - 2*10 + 10.5| = 1 m along rows
  const ImageStats s = image_stats({smooth}), z = image_stats({zigzag});
  EXPECT_DOUBLE_EQ(s.rough_horizontal.counts[0], s.rough_horizontal.total());  // all below 1 mm
  EXPECT_DOUBLE_EQ(s.rough_horizontal.total(), 4.0 * 30);                      // triples per row x rows
  EXPECT_DOUBLE_EQ(s.rough_vertical.total(), 2.0 * 32);
  const Histogram& h = z.rough_horizontal;
  const auto it = std::upper_bound(h.edges.begin(), h.edges.end(), 1.0);
  EXPECT_DOUBLE_EQ(h.counts[size_t(it - h.edges.begin()) - 1], h.total());  // all in the bin holding 1 m
  EXPECT_DOUBLE_EQ(z.rough_vertical.counts[0], z.rough_vertical.total());   // columns stay flat
}

TEST(Realism, NoReturnGapsWeightedByPixels) {
  RangeImage img = flat(1, 40, 10.f);
  for (int c = 10; c < 15; ++c) img.at(0, c) = 0.f;  // one gap of 5
  img.at(0, 30) = 0.f;                               // one of 1
  const ImageStats s = image_stats({img});
  EXPECT_DOUBLE_EQ(s.gaps.counts[0], 1.0);  // [1, 2)
  EXPECT_DOUBLE_EQ(s.gaps.counts[2], 5.0);  // [4, 8): five pixels
  EXPECT_DOUBLE_EQ(s.gaps.total(), 6.0);
}

TEST(Realism, DepthEdgesAndMixedPixels) {
  // A row: 10 m on the left, 20 m on the right; one image with a pixel at 15 m between.
  RangeImage sharp = flat(1, 20, 10.f), mixed;
  for (int c = 10; c < 20; ++c) sharp.at(0, c) = 20.f;
  mixed = sharp;
  mixed.at(0, 10) = 15.f;
  const ImageStats s = image_stats({sharp}), m = image_stats({mixed});
  EXPECT_DOUBLE_EQ(s.edges, 2.0);  // a clean step: the last pixel on each side (u = 9, 10)
  EXPECT_DOUBLE_EQ(s.mixed, 0.0);
  EXPECT_DOUBLE_EQ(m.edges, 1.0);  // with a pixel between, only it has flat-sided neighbours 10 and 20 m
  EXPECT_DOUBLE_EQ(m.mixed, 1.0);
  EXPECT_DOUBLE_EQ(mixed_fraction(m), 1.0);
  RangeImage on_side = mixed;
  on_side.at(0, 10) = 19.95f;  // within 10% of the jump from the far side: not mixed
  const ImageStats o = image_stats({on_side});
  EXPECT_DOUBLE_EQ(o.edges, 2.0);
  EXPECT_DOUBLE_EQ(o.mixed, 0.0);
  EXPECT_NEAR(edge_density(o), 2.0 / 20, 1e-12);
  RangeImage ramp = flat(1, 20, 10.f);  // a surface seen obliquely: not an edge (sides not flat)
  for (int c = 0; c < 20; ++c) ramp.at(0, c) = 10.f + 0.8f * c;
  EXPECT_DOUBLE_EQ(image_stats({ramp}).edges, 0.0);
}

TEST(Realism, IntensityByRange) {
  RangeImage img = flat(2, 10, 3.f);
  for (int c = 0; c < 10; ++c) img.at(1, c) = 12.f, img.intensity[size_t(10 + c)] = 0.7f;
  const std::vector<double> g = intensity_by_range(image_stats({img}));
  EXPECT_NEAR(g[0], 0.3, 1e-6);  // 0-5 m
  EXPECT_NEAR(g[2], 0.7, 1e-6);  // 10-15 m
  EXPECT_TRUE(std::isnan(g[1]));
}

TEST(Realism, BilinearErrorOfRowsItCannotSee) {
  RangeImage img = flat(64, 8, 0.f);
  for (int r = 0; r < 64; ++r)
    for (int c = 0; c < 8; ++c)
      img.at(r, c) = 10.f + float(r);  // linear: exact between kept rows 0, 4, ..., 60
  const ImageStats s = image_stats({img});
  EXPECT_NEAR(bilinear_mae(s), (1.0 + 2.0 + 3.0) / 64, 1e-6);             // rows 61-63 repeat row 60
  EXPECT_TRUE(std::isnan(bilinear_mae(image_stats({flat(6, 8, 1.f)}))));  // 6 rows: not measured
}

TEST(Realism, RealHalvesGiveTheNoiseFloor) {
  // Even images return everywhere, odd ones miss row 0: the halves' fractions are 1 and 0.75.
  const std::vector<RangeImage> real = {flat(4, 32, 10.f), flat(4, 32, 10.f, {0}), flat(4, 32, 10.f),
                                        flat(4, 32, 10.f, {0})};
  const RealismReport r = compare_realism(real, {flat(4, 32, 10.f)});
  EXPECT_NEAR(stat(r, "return fraction").floor, 0.25, 1e-12);
  EXPECT_NEAR(stat(r, "return fraction").distance, 0.125, 1e-12);
  EXPECT_TRUE(std::isnan(compare_realism({real[0]}, {real[0]}).stats[0].floor));  // one real image: no halves
}

TEST(Realism, SizesMustAgreeAndSetsMustNotBeEmpty) {
  EXPECT_THROW(compare_realism({}, {flat(4, 8, 1.f)}), UsageError);
  EXPECT_THROW(compare_realism({flat(4, 8, 1.f)}, {}), UsageError);
  EXPECT_THROW(compare_realism({flat(4, 8, 1.f)}, {flat(4, 9, 1.f)}), DataError);
}

TEST(Realism, TableJsonAndPicture) {
  const RealismReport r =
      compare_realism({flat(8, 64, 10.f, {0}), flat(8, 64, 12.f, {0})}, {flat(8, 64, 11.f)});
  const std::string t = realism_table(r);
  for (const RealismRow& s : r.stats) EXPECT_NE(t.find(s.name), std::string::npos) << s.name;
  EXPECT_NE(t.find("summary"), std::string::npos);
  const nlohmann::json j = realism_json(r);
  EXPECT_EQ(j["stats"].size(), r.stats.size());
  EXPECT_EQ(j["per_row"]["real"]["returns"].size(), 8u);
  EXPECT_TRUE(j["per_row"]["real"]["median_range"][0].is_null());  // no returns in row 0
  EXPECT_EQ(j["histograms"]["range_m"]["edges"].size(), j["histograms"]["range_m"]["real"].size() + 1);
  const fs::path dir = fresh_dir("png");
  write_realism_png((dir / "r.png").string(), r);
  const std::string png = read_file((dir / "r.png").string());
  ASSERT_GT(png.size(), 8u);
  EXPECT_EQ(png.substr(1, 3), "PNG");
  fs::remove_all(dir);
}

TEST(Realism, ReadsFlatFoldersAndDatasetLayouts) {
  const SensorProfile p = builtin_profile("kitti");
  const fs::path flat_dir = fresh_dir("flat"), ds = fresh_dir("ds");
  write_range_image((flat_dir / "a.npy").string(), flat(64, 1024, 10.f));
  write_range_image((flat_dir / "b.npy").string(), flat(64, 1024, 11.f));
  write_atomic((flat_dir / "notes.txt").string(), std::string("ignored"));
  fs::create_directories(ds / "train"), fs::create_directories(ds / "val");
  write_range_image((ds / "train" / "00000000.npy").string(), flat(64, 1024, 5.f));
  write_range_image((ds / "val" / "00000000.npy").string(), flat(64, 1024, 6.f));
  PointCloud cloud;  // a scan: projected with the profile
  cloud.points.push_back({10.f, 0.f, -1.f, 0.5f});
  write_scan((ds / "val" / "00000001.bin").string(), cloud);
  const auto a = read_image_folder(flat_dir.string(), p);
  ASSERT_EQ(a.size(), 2u);
  EXPECT_FLOAT_EQ(a[1].range[0], 11.f);
  const auto b = read_image_folder(ds.string(), p);
  ASSERT_EQ(b.size(), 3u);  // train first, then val in name order
  EXPECT_FLOAT_EQ(b[0].range[5], 5.f);
  EXPECT_FLOAT_EQ(b[1].range[5], 6.f);
  size_t returns = 0;
  for (float r : b[2].range) returns += r > 0.f;
  EXPECT_EQ(returns, 1u);
  EXPECT_EQ(read_image_folder(ds.string(), p, 1).size(), 1u);
  fs::remove_all(flat_dir), fs::remove_all(ds);
}

TEST(Realism, FolderErrorsNameThePath) {
  const SensorProfile p = builtin_profile("kitti");
  const fs::path empty = fresh_dir("empty"), wrong = fresh_dir("wrong");
  write_range_image((wrong / "x.npy").string(), flat(32, 1024, 10.f));
  auto message = [&](const std::string& dir) {
    try {
      read_image_folder(dir, p);
    } catch (const DataError& e) {
      return std::string(e.what());
    }
    return std::string("no DataError");
  };
  EXPECT_NE(message((empty / "absent").string()).find("absent: not a folder"), std::string::npos);
  EXPECT_NE(message(empty.string()).find("no scans"), std::string::npos);
  const std::string m = message(wrong.string());
  EXPECT_NE(m.find((wrong / "x.npy").string()), std::string::npos) << m;
  EXPECT_NE(m.find("32 x 1024"), std::string::npos) << m;
  fs::remove_all(empty), fs::remove_all(wrong);
}
