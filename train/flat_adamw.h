// AdamW's update over whole parameter groups at once. torch::optim::AdamW
// runs ~6 tensor ops per parameter; on a small network (~200 parameter
// tensors) that was a fifth of a training step on the CPU. Here each group's
// parameters, gradients and moments live in one buffer each, as views, so a
// step is a handful of ops per group, and data-parallel averaging is one
// all-reduce per group. The arithmetic is AdamW's, op for op, so results are
// identical; the optimizer keeps its per-parameter state (exp_avg,
// exp_avg_sq, step), so checkpoints stay the reference's format.
#pragma once
#include <torch/torch.h>

#include <vector>

namespace tulip {

class FlatAdamW {
 public:
  // Moves the parameters of `optim` (and their gradients and moments, created
  // if missing) into per-group buffers; the parameter tensors keep their
  // identity, so modules and the optimizer see the same values. Call after
  // any restore of weights or optimizer state, and after moving the network
  // to its device. Falls back to optim.step() when a group mixes devices or
  // dtypes or its parameters are at different step counts.
  explicit FlatAdamW(torch::optim::AdamW& optim);

  bool flat() const { return flat_; }
  void step();
  void zero_grad();
  // The gradient tensors to reduce or unscale in place: one per group when
  // flat, else every parameter's.
  std::vector<torch::Tensor> gradients();

 private:
  struct Group {
    torch::Tensor param, grad, exp_avg, exp_avg_sq;
    std::vector<torch::optim::AdamWParamState*> states;
    int64_t step = 0;
  };
  torch::optim::AdamW& optim_;
  std::vector<Group> groups_;
  bool flat_ = false;
};

}  // namespace tulip
