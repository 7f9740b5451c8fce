// The one worker pool of the torch-free library: job(i) for every i in
// [0, n) on a few threads, each taking the next index.
#pragma once
#include <chrono>
#include <cstddef>
#include <functional>

namespace tulip {

// `threads` <= 0: one per hardware thread.
int resolve_threads(int threads);

// Runs job(i) for i in [0, n) on min(threads, n) workers (resolve_threads);
// with one worker, on the calling thread. The first exception stops the
// workers from taking new indices and is rethrown here once all have
// stopped. tick(done), when given, runs on the calling thread every
// `tick_every` while the workers run, and once at the end (done = jobs finished).
void parallel_for_each(size_t n, int threads, const std::function<void(size_t)>& job,
                       const std::function<void(size_t)>& tick = {},
                       std::chrono::milliseconds tick_every = std::chrono::milliseconds(100));

}  // namespace tulip
