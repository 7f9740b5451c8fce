// Which samples a rank sees in an epoch, with torch's DistributedSampler
// semantics (drop_last=False): the epoch's order (torch's permutation for
// seed + epoch when shuffling, else 0..n-1) is padded by repeating its head
// to a multiple of `world`, and rank r takes positions r, r + world, ...
// Every rank therefore gets ceil(n / world) indices.
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

namespace tulip {

// Permutation of 0..n-1 for an epoch: exactly torch.randperm(n) with a
// generator seeded by seed + epoch, as DistributedSampler draws it (so seed 0
// gives the reference's order; note (seed, epoch + 1) == (seed + 1, epoch)).
std::vector<size_t> epoch_permutation(size_t n, uint64_t seed, uint64_t epoch);

struct ShardOptions {
  bool shuffle = true;
  uint64_t seed = 0;
  int rank = 0;
  int world = 1;
};

// Indices of `rank` for `epoch`, in the order it visits them.
// UsageError when rank is not in [0, world) or n == 0.
std::vector<size_t> shard_indices(size_t n, const ShardOptions& opt, uint64_t epoch);

}  // namespace tulip
