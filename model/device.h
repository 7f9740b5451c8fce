// The compute device is a parameter everywhere: "cpu", "cuda", "cuda:N".
#pragma once
#include <torch/torch.h>

#include <string>

namespace tulip {

// Throws UsageError for an unknown name or a CUDA device this build or
// machine does not have.
torch::Device parse_device(const std::string& name);

// Intra-op threads: `n` > 0, else OMP_NUM_THREADS when set, else every core
// divided among `processes` (Debian's LibTorch starts with one thread).
void configure_threads(int n = 0, int processes = 1);

// configure_threads for one scope: the caller's thread count comes back on exit.
class ScopedThreads {
 public:
  ScopedThreads(int n, int processes);
  ~ScopedThreads();
  ScopedThreads(const ScopedThreads&) = delete;
  ScopedThreads& operator=(const ScopedThreads&) = delete;

 private:
  int before_;
};

}  // namespace tulip
