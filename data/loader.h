// Batches for training and validation: worker threads build whole batches
// ahead of the consumer (at most `prefetch` ready or in flight) and hand them
// over in order, so the batches are identical for any number of workers.
#pragma once
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <exception>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "data/dataset.h"
#include "data/sampler.h"

namespace tulip {

struct LoaderOptions {
  size_t batch = 8;
  bool shuffle = true;     // epoch permutation seeded by (seed, epoch)
  bool drop_last = false;  // drop this rank's last incomplete batch
  bool augment = true;     // roll/crop drawn per sample (train_sample); false: eval_sample
  uint64_t seed = 0;
  int rank = 0, world = 1; // data-parallel shard (DistributedSampler semantics)
  int workers = 2;         // 0: load in the calling thread
  int prefetch = 4;        // batches built ahead of the consumer
};

// Float32, contiguous, C order: torch::from_blob(input.data(), {size, 1, input_rows, cols}).
struct Batch {
  size_t size = 0;
  int input_rows = 0, target_rows = 0, cols = 0;
  std::vector<float> input;    // size x 1 x input_rows x cols
  std::vector<float> target;   // size x 1 x target_rows x cols
  std::vector<size_t> indices; // dataset index of each sample
};

// The batch made of `indices` (network space); the loader's unit of work.
Batch make_batch(const Dataset& ds, const std::vector<size_t>& indices, bool augment, uint64_t seed, uint64_t epoch);

class Loader {
 public:
  // `ds` must outlive the loader. UsageError on batch 0, bad rank/world.
  Loader(const Dataset& ds, LoaderOptions opt);
  ~Loader();
  Loader(const Loader&) = delete;
  Loader& operator=(const Loader&) = delete;

  // Batches per epoch for this rank.
  size_t batches() const;
  // This rank's indices for `epoch` (before batching).
  std::vector<size_t> indices(uint64_t epoch) const;

  // Begins an epoch (stopping any unfinished one) and starts prefetching.
  // `first_batch` > 0 skips that many batches without loading them (resuming
  // mid-epoch gives exactly the batches an uninterrupted run would see).
  void start(uint64_t epoch, size_t first_batch = 0);
  // The next batch of the epoch; false when the epoch is over (or before the
  // first start). A loading
  // error (e.g. a bad file) is rethrown here, at the batch it belongs to.
  bool next(Batch& out);

 private:
  void stop();
  void work();
  std::vector<size_t> batch_indices(size_t b) const;

  const Dataset& ds_;
  LoaderOptions opt_;
  uint64_t epoch_ = 0;
  std::vector<size_t> order_;
  size_t batches_ = 0;

  std::mutex mu_;
  std::condition_variable cv_;
  bool stopping_ = false;
  size_t claimed_ = 0;   // next batch a worker takes
  size_t consumed_ = 0;  // next batch handed out
  std::map<size_t, Batch> ready_;
  std::map<size_t, std::exception_ptr> failed_;
  std::vector<std::thread> threads_;
};

}  // namespace tulip
