#include <gtest/gtest.h>

#include <algorithm>
#include <numeric>
#include <set>

#include "data/sampler.h"
#include "util/error.h"

using namespace tulip;

TEST(Sampler, PermutationIsSeededPerEpoch) {
  auto a = epoch_permutation(100, 5, 0);
  auto sorted = a;
  std::sort(sorted.begin(), sorted.end());
  std::vector<size_t> iota(100);
  std::iota(iota.begin(), iota.end(), size_t(0));
  EXPECT_EQ(sorted, iota);
  EXPECT_NE(a, iota);
  EXPECT_EQ(epoch_permutation(100, 5, 0), a);  // same seed, same epoch: same order
  EXPECT_NE(epoch_permutation(100, 5, 1), a);  // next epoch: another order
  EXPECT_NE(epoch_permutation(100, 6, 0), a);  // another seed: another order
  EXPECT_EQ(epoch_permutation(1, 5, 0), std::vector<size_t>{0});
  EXPECT_TRUE(epoch_permutation(0, 5, 0).empty());
}

TEST(Sampler, PermutationIsTorchRandperm) {
  // torch.randperm(n, generator=torch.Generator().manual_seed(s)), recorded with LibTorch.
  EXPECT_EQ(epoch_permutation(10, 0, 0), (std::vector<size_t>{4, 1, 7, 5, 3, 9, 0, 8, 6, 2}));
  EXPECT_EQ(epoch_permutation(5, 0, 1), (std::vector<size_t>{0, 4, 2, 3, 1}));  // seed + epoch = 1
  auto p = epoch_permutation(37, 5, 2);                                         // seed + epoch = 7
  EXPECT_EQ(std::vector<size_t>(p.begin(), p.begin() + 10), (std::vector<size_t>{18, 5, 8, 29, 17, 24, 23, 36, 32, 26}));
  auto q = epoch_permutation(1000, 12345, 0);
  EXPECT_EQ(std::vector<size_t>(q.begin(), q.begin() + 10), (std::vector<size_t>{690, 394, 777, 772, 676, 857, 14, 924, 621, 358}));
}

TEST(Sampler, UnshuffledPadsLikeDistributedSampler) {
  // torch: indices [0..4] padded with the head to 6 -> [0,1,2,3,4,0]; rank r takes r::2.
  ShardOptions o;
  o.shuffle = false;
  o.world = 2;
  o.rank = 0;
  EXPECT_EQ(shard_indices(5, o, 0), (std::vector<size_t>{0, 2, 4}));
  o.rank = 1;
  EXPECT_EQ(shard_indices(5, o, 0), (std::vector<size_t>{1, 3, 0}));
  // Padding longer than the set repeats it: n=2, world=5 -> [0,1,0,1,0].
  o.world = 5;
  o.rank = 4;
  EXPECT_EQ(shard_indices(2, o, 0), (std::vector<size_t>{0}));
  o.rank = 3;
  EXPECT_EQ(shard_indices(2, o, 0), (std::vector<size_t>{1}));
}

TEST(Sampler, ShardsCoverTheEpochDisjointly) {
  for (size_t n : {size_t(12), size_t(13), size_t(29)})
    for (int world : {1, 2, 3, 4}) {
      const size_t per = (n + world - 1) / world;
      std::vector<size_t> all;
      for (int r = 0; r < world; ++r) {
        ShardOptions o{true, 42, r, world};
        auto s = shard_indices(n, o, 3);
        EXPECT_EQ(s.size(), per);
        all.insert(all.end(), s.begin(), s.end());
      }
      // Interleaving the ranks gives back the padded permutation.
      auto perm = epoch_permutation(n, 42, 3);
      for (size_t k = 0; k < per * world; ++k) {
        ShardOptions o{true, 42, int(k % world), world};
        EXPECT_EQ(shard_indices(n, o, 3)[k / world], perm[k % n]);
      }
      std::set<size_t> distinct(all.begin(), all.end());
      EXPECT_EQ(distinct.size(), n);  // every sample, each padding one repeated
      EXPECT_EQ(all.size() - n, per * world - n);
    }
}

TEST(Sampler, BadRank) {
  EXPECT_THROW(shard_indices(10, {true, 0, 2, 2}, 0), UsageError);
  EXPECT_THROW(shard_indices(10, {true, 0, -1, 2}, 0), UsageError);
  EXPECT_THROW(shard_indices(10, {true, 0, 0, 0}, 0), UsageError);
  EXPECT_THROW(shard_indices(0, {true, 0, 0, 1}, 0), UsageError);
}
