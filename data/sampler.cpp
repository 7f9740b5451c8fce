#include "data/sampler.h"

#include <numeric>
#include <random>
#include <string>
#include <utility>

#include "util/error.h"

namespace tulip {

// torch's CPU generator is the standard mt19937 seeded with the low 32 bits,
// and randperm swaps r[i] with r[i + random() % (n - i)] (for n < 2^32 / 20).
std::vector<size_t> epoch_permutation(size_t n, uint64_t seed, uint64_t epoch) {
  std::vector<size_t> p(n);
  std::iota(p.begin(), p.end(), size_t(0));
  std::mt19937 rng{uint32_t(seed + epoch)};
  for (size_t i = 0; i + 1 < n; ++i) std::swap(p[i], p[i + rng() % (n - i)]);
  return p;
}

std::vector<size_t> shard_indices(size_t n, const ShardOptions& opt, uint64_t epoch) {
  if (opt.world < 1 || opt.rank < 0 || opt.rank >= opt.world)
    throw UsageError("rank " + std::to_string(opt.rank) + " is not in [0, world size " + std::to_string(opt.world) + ")");
  if (n == 0) throw UsageError("cannot shard an empty dataset");
  std::vector<size_t> order(n);
  if (opt.shuffle) {
    order = epoch_permutation(n, opt.seed, epoch);
  } else {
    std::iota(order.begin(), order.end(), size_t(0));
  }
  const size_t world = size_t(opt.world);
  const size_t per_rank = (n + world - 1) / world;
  std::vector<size_t> out;
  out.reserve(per_rank);
  // Position k of the padded order is order[k mod n] (torch repeats the head).
  for (size_t k = size_t(opt.rank); k < per_rank * world; k += world) out.push_back(order[k % n]);
  return out;
}

}  // namespace tulip
