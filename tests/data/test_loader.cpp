#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <set>

#include "data/loader.h"
#include "helpers.h"
#include "util/error.h"

using namespace tulip;
using namespace tulip::testing;

namespace {

SensorProfile small_profile() {
  SensorProfile p = builtin_profile("kitti");
  p.rows = p.full_rows = 8;
  p.cols = 16;
  return p;
}

void write_frames(const fs::path& root, int n) {
  for (int k = 0; k < n; ++k) {
    char name[32];
    std::snprintf(name, sizeof name, "%04d.npy", k);
    write_image(root / "train" / name, 8, 16, [&](int r, int c) { return pattern(k, r, c); });
  }
}

DataConfig augmented(const Scratch& d) {
  DataConfig cfg = data_config(d.str(), small_profile(), 4);
  cfg.transform.roll = true;
  cfg.transform.crop_width = 12;
  return cfg;
}

std::vector<Batch> epoch(Loader& l, uint64_t e) {
  std::vector<Batch> out;
  l.start(e);
  Batch b;
  while (l.next(b)) out.push_back(b);
  return out;
}

}  // namespace

TEST(Loader, BatchLayoutMatchesSamples) {
  Scratch d;
  write_frames(d.path(), 5);
  Dataset ds(augmented(d), Split::Train);
  LoaderOptions o;
  o.batch = 2;
  o.seed = 9;
  Loader l(ds, o);
  EXPECT_EQ(l.batches(), 3u);
  auto bs = epoch(l, 4);
  ASSERT_EQ(bs.size(), 3u);
  EXPECT_EQ(bs[2].size, 1u);  // the last, incomplete batch is kept
  std::vector<size_t> seen;
  for (const auto& b : bs) {
    EXPECT_EQ(b.input_rows, 2);
    EXPECT_EQ(b.target_rows, 8);
    EXPECT_EQ(b.cols, 12);
    ASSERT_EQ(b.input.size(), b.size * 2 * 12);
    ASSERT_EQ(b.target.size(), b.size * 8 * 12);
    for (size_t k = 0; k < b.size; ++k) {
      Sample s = ds.train_sample(b.indices[k], 9, 4);
      EXPECT_TRUE(std::equal(s.input.data.begin(), s.input.data.end(), b.input.begin() + k * 24));
      EXPECT_TRUE(std::equal(s.target.data.begin(), s.target.data.end(), b.target.begin() + k * 96));
      seen.push_back(b.indices[k]);
    }
  }
  EXPECT_EQ(seen, l.indices(4));
  std::sort(seen.begin(), seen.end());
  EXPECT_EQ(seen, (std::vector<size_t>{0, 1, 2, 3, 4}));
}

TEST(Loader, ThreadsGiveTheSingleThreadedBatches) {
  Scratch d;
  write_frames(d.path(), 23);
  Dataset ds(augmented(d), Split::Train);
  LoaderOptions o;
  o.batch = 3;
  o.seed = 1;
  o.workers = 0;
  Loader single(ds, o);
  o.workers = 4;
  o.prefetch = 2;
  Loader threaded(ds, o);
  for (uint64_t e : {0, 1, 2}) {
    auto a = epoch(single, e), b = epoch(threaded, e);
    ASSERT_EQ(a.size(), 8u);
    ASSERT_EQ(a.size(), b.size());
    for (size_t k = 0; k < a.size(); ++k) {
      EXPECT_EQ(a[k].indices, b[k].indices);
      EXPECT_EQ(a[k].input, b[k].input);
      EXPECT_EQ(a[k].target, b[k].target);
    }
  }
}

TEST(Loader, OrderPerSeedAndEpoch) {
  Scratch d;
  write_frames(d.path(), 16);
  Dataset ds(data_config(d.str(), small_profile(), 4), Split::Train);
  LoaderOptions o;
  o.batch = 4;
  o.seed = 3;
  Loader a(ds, o), b(ds, o);
  auto order = [](const std::vector<Batch>& bs) {
    std::vector<size_t> v;
    for (const auto& x : bs) v.insert(v.end(), x.indices.begin(), x.indices.end());
    return v;
  };
  auto e0 = order(epoch(a, 0));
  EXPECT_EQ(order(epoch(b, 0)), e0);   // same seed and epoch
  EXPECT_NE(order(epoch(a, 1)), e0);   // another epoch
  EXPECT_EQ(order(epoch(a, 0)), e0);   // restarting an epoch repeats it
  o.seed = 4;
  Loader c(ds, o);
  EXPECT_NE(order(epoch(c, 0)), e0);
  o.shuffle = false;
  Loader plain(ds, o);
  auto p = order(epoch(plain, 7));
  for (size_t i = 0; i < p.size(); ++i) EXPECT_EQ(p[i], i);
}

TEST(Loader, ResumeMidEpoch) {
  Scratch d;
  write_frames(d.path(), 11);
  Dataset ds(augmented(d), Split::Train);
  LoaderOptions o;
  o.batch = 3;
  o.seed = 2;
  Loader l(ds, o);
  auto whole = epoch(l, 5);
  ASSERT_EQ(whole.size(), 4u);
  l.start(5, 2);
  Batch b;
  for (size_t k = 2; k < 4; ++k) {
    ASSERT_TRUE(l.next(b));
    EXPECT_EQ(b.indices, whole[k].indices);
    EXPECT_EQ(b.target, whole[k].target);
  }
  EXPECT_FALSE(l.next(b));
  l.start(5, 9);  // past the end: an empty epoch
  EXPECT_FALSE(l.next(b));
}

TEST(Loader, DropLast) {
  Scratch d;
  write_frames(d.path(), 10);
  Dataset ds(data_config(d.str(), small_profile(), 4), Split::Train);
  LoaderOptions o;
  o.batch = 4;
  o.drop_last = true;
  Loader l(ds, o);
  EXPECT_EQ(l.batches(), 2u);
  auto bs = epoch(l, 0);
  ASSERT_EQ(bs.size(), 2u);
  EXPECT_EQ(bs[1].size, 4u);
  o.drop_last = false;
  Loader k(ds, o);
  EXPECT_EQ(k.batches(), 3u);
}

TEST(Loader, TwoRanksSplitTheOneRankBatches) {
  // What data-parallel training relies on: rank 0 and rank 1 with batch b
  // together hold exactly the samples of the 1-rank batch 2b, with the same
  // augmentation (it depends on the dataset index, not on the rank).
  Scratch d;
  write_frames(d.path(), 12);
  Dataset ds(augmented(d), Split::Train);
  LoaderOptions o;
  o.batch = 4;
  o.seed = 5;
  Loader one(ds, o);
  o.batch = 2;
  o.world = 2;
  o.rank = 0;
  Loader r0(ds, o);
  o.rank = 1;
  Loader r1(ds, o);
  auto a = epoch(one, 2), b0 = epoch(r0, 2), b1 = epoch(r1, 2);
  ASSERT_EQ(a.size(), 3u);
  ASSERT_EQ(b0.size(), 3u);
  ASSERT_EQ(b1.size(), 3u);
  const size_t per = 8 * 12;
  for (size_t k = 0; k < a.size(); ++k) {
    std::multiset<size_t> whole(a[k].indices.begin(), a[k].indices.end()), parts;
    parts.insert(b0[k].indices.begin(), b0[k].indices.end());
    parts.insert(b1[k].indices.begin(), b1[k].indices.end());
    EXPECT_EQ(whole, parts);
    for (const Batch* part : {&b0[k], &b1[k]})
      for (size_t j = 0; j < part->size; ++j) {
        size_t pos = std::find(a[k].indices.begin(), a[k].indices.end(), part->indices[j]) - a[k].indices.begin();
        EXPECT_TRUE(std::equal(part->target.begin() + j * per, part->target.begin() + (j + 1) * per,
                               a[k].target.begin() + pos * per));
      }
  }
}

TEST(Loader, BadFileErrorReachesTheConsumer) {
  Scratch d;
  write_frames(d.path(), 6);
  write_image(d.path() / "train" / "0003.npy", 8, 10, [](int, int) { return 5.f; });
  Dataset ds(data_config(d.str(), small_profile(), 4), Split::Train);
  for (int workers : {0, 3}) {
    LoaderOptions o;
    o.batch = 2;
    o.shuffle = false;
    o.workers = workers;
    Loader l(ds, o);
    l.start(0);
    Batch b;
    ASSERT_TRUE(l.next(b));  // 0000, 0001
    try {
      l.next(b);  // 0002, 0003
      FAIL() << "no error";
    } catch (const DataError& e) {
      EXPECT_NE(std::string(e.what()).find("0003.npy: shape 8 x 10, expected 8 x 16"), std::string::npos) << e.what();
    }
  }
}

TEST(Loader, BadOptions) {
  Scratch d;
  write_frames(d.path(), 2);
  Dataset ds(data_config(d.str(), small_profile(), 4), Split::Train);
  LoaderOptions o;
  o.batch = 0;
  EXPECT_THROW(Loader(ds, o), UsageError);
  o.batch = 1;
  o.rank = 2;
  o.world = 2;
  EXPECT_THROW(Loader(ds, o), UsageError);
}
