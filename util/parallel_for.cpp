#include "util/parallel_for.h"

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace tulip {

int resolve_threads(int threads) {
  return threads > 0 ? threads : int(std::max(1u, std::thread::hardware_concurrency()));
}

void parallel_for_each(size_t n, int threads, const std::function<void(size_t)>& job,
                       const std::function<void(size_t)>& tick, std::chrono::milliseconds tick_every) {
  const size_t workers = std::min(n, size_t(resolve_threads(threads)));
  std::atomic<size_t> next{0}, done{0};
  std::exception_ptr error;
  std::mutex mu;
  std::condition_variable finished;
  size_t running = workers;
  auto worker = [&] {
    for (size_t i; (i = next++) < n;) {
      try {
        job(i);
      } catch (...) {
        std::lock_guard<std::mutex> lock(mu);
        if (!error) error = std::current_exception();
        next = n;
        break;
      }
      ++done;
    }
    std::lock_guard<std::mutex> lock(mu);
    if (--running == 0) finished.notify_all();
  };
  if (workers <= 1) {
    // On the calling thread: ticks between jobs.
    auto last = std::chrono::steady_clock::now();
    for (size_t i = 0; i < n; ++i) {
      job(i);
      ++done;
      if (tick && std::chrono::steady_clock::now() - last >= tick_every) {
        tick(done);
        last = std::chrono::steady_clock::now();
      }
    }
  } else {
    std::vector<std::thread> pool;
    for (size_t k = 0; k < workers; ++k) pool.emplace_back(worker);
    {
      std::unique_lock<std::mutex> lock(mu);
      while (running > 0) {
        if (finished.wait_for(lock, tick_every, [&] { return running == 0; })) break;
        if (tick) {
          lock.unlock();
          tick(done);
          lock.lock();
        }
      }
    }
    for (auto& t : pool) t.join();
  }
  if (error) std::rethrow_exception(error);
  if (tick) tick(done);
}

}  // namespace tulip
