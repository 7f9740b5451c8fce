#include "data/loader.h"

#include <algorithm>

#include "util/error.h"

namespace tulip {

Batch make_batch(const Dataset& ds, const std::vector<size_t>& indices, bool augment, uint64_t seed, uint64_t epoch) {
  Batch b;
  b.size = indices.size();
  b.input_rows = ds.input_rows();
  b.target_rows = ds.target_rows();
  b.cols = ds.cols();
  b.indices = indices;
  const size_t in_n = size_t(b.input_rows) * b.cols, tg_n = size_t(b.target_rows) * b.cols;
  b.input.resize(b.size * in_n);
  b.target.resize(b.size * tg_n);
  for (size_t k = 0; k < b.size; ++k) {
    Sample s = augment ? ds.train_sample(indices[k], seed, epoch) : ds.eval_sample(indices[k]);
    std::copy(s.input.data.begin(), s.input.data.end(), b.input.begin() + k * in_n);
    std::copy(s.target.data.begin(), s.target.data.end(), b.target.begin() + k * tg_n);
  }
  return b;
}

Loader::Loader(const Dataset& ds, LoaderOptions opt) : ds_(ds), opt_(opt) {
  if (opt_.batch == 0) throw UsageError("batch size must be at least 1");
  if (opt_.workers < 0) throw UsageError("worker count must not be negative");
  opt_.prefetch = std::max(opt_.prefetch, 1);
  order_ = indices(0);  // validates rank/world
}

Loader::~Loader() { stop(); }

std::vector<size_t> Loader::indices(uint64_t epoch) const {
  return shard_indices(ds_.size(), {opt_.shuffle, opt_.seed, opt_.rank, opt_.world}, epoch);
}

size_t Loader::batches() const {
  const size_t n = order_.size();
  return opt_.drop_last ? n / opt_.batch : (n + opt_.batch - 1) / opt_.batch;
}

std::vector<size_t> Loader::batch_indices(size_t b) const {
  const size_t first = b * opt_.batch, last = std::min(first + opt_.batch, order_.size());
  return std::vector<size_t>(order_.begin() + first, order_.begin() + last);
}

void Loader::stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stopping_ = true;
  }
  cv_.notify_all();
  for (auto& t : threads_) t.join();
  threads_.clear();
}

void Loader::start(uint64_t epoch, size_t first_batch) {
  stop();
  epoch_ = epoch;
  order_ = indices(epoch);
  batches_ = batches();
  stopping_ = false;
  claimed_ = consumed_ = std::min(first_batch, batches_);
  ready_.clear();
  failed_.clear();
  for (int i = 0; i < opt_.workers; ++i) threads_.emplace_back([this] { work(); });
}

void Loader::work() {
  for (;;) {
    size_t b;
    {
      std::unique_lock<std::mutex> lock(mu_);
      cv_.wait(lock, [&] { return stopping_ || claimed_ >= batches_ || claimed_ < consumed_ + size_t(opt_.prefetch); });
      if (stopping_ || claimed_ >= batches_) return;
      b = claimed_++;
    }
    Batch batch;
    std::exception_ptr error;
    try {
      batch = make_batch(ds_, batch_indices(b), opt_.augment, opt_.seed, epoch_);
    } catch (...) {
      error = std::current_exception();
    }
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (error) failed_[b] = error; else ready_[b] = std::move(batch);
    }
    cv_.notify_all();
  }
}

bool Loader::next(Batch& out) {
  if (threads_.empty()) {  // synchronous (workers == 0)
    if (consumed_ >= batches_) return false;
    out = make_batch(ds_, batch_indices(consumed_++), opt_.augment, opt_.seed, epoch_);
    return true;
  }
  std::unique_lock<std::mutex> lock(mu_);
  if (consumed_ >= batches_) return false;
  const size_t b = consumed_;
  cv_.wait(lock, [&] { return ready_.count(b) || failed_.count(b); });
  ++consumed_;
  auto f = failed_.find(b);
  std::exception_ptr error = f != failed_.end() ? f->second : nullptr;
  if (error) {
    failed_.erase(f);
  } else {
    out = std::move(ready_[b]);
    ready_.erase(b);
  }
  lock.unlock();
  cv_.notify_all();
  if (error) std::rethrow_exception(error);
  return true;
}

}  // namespace tulip
