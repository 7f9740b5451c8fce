// Data parallelism on LibTorch's c10d: Gloo on CPU, NCCL on CUDA builds.
// Launch with torchrun's variables (RANK, WORLD_SIZE, LOCAL_RANK,
// MASTER_ADDR, MASTER_PORT) or with `tulip train --nproc N`.
#pragma once
#include <torch/torch.h>

#include <memory>
#include <string>
#include <vector>

namespace c10d {
class ProcessGroup;
}

namespace tulip {

struct DistEnv {
  int rank = 0, world_size = 1, local_rank = 0;
  std::string master_addr = "127.0.0.1";
  int master_port = 29500;
  // From the environment; world_size 1 when WORLD_SIZE is unset.
  static DistEnv from_environment();
};

class Distributed {
 public:
  // world_size 1: no process group, every call is a no-op.
  Distributed(const DistEnv& env, const torch::Device& device);
  ~Distributed();
  int rank() const { return env_.rank; }
  int world_size() const { return env_.world_size; }
  bool is_main() const { return env_.rank == 0; }
  const DistEnv& env() const { return env_; }

  // Rank 0's values to every rank (initial weights).
  void broadcast(const std::vector<torch::Tensor>& tensors);
  // Sum over ranks, divided by world size, in place (gradients).
  void average(const std::vector<torch::Tensor>& tensors);
  // Sum of a scalar over ranks.
  double sum(double value);
  void barrier();

 private:
  DistEnv env_;
  torch::Device device_;
  c10::intrusive_ptr<c10d::ProcessGroup> pg_;
};

// Starts `nproc` copies of this program (argv, with `--nproc` removed by the
// caller) with torchrun's variables set, waits for all, returns the first
// non-zero exit status (0 when all succeeded). Kills the rest if one fails.
int launch_local_workers(int nproc, const std::vector<std::string>& argv, int master_port);

}  // namespace tulip
