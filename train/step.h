// One micro-step of training: the loss (under autocast when asked), its
// backward pass, and at each accumulation boundary the ranks' mean
// gradient, the unscaling and the optimizer step.
#pragma once
#include <torch/torch.h>

#include <cstdint>

#include "model/network.h"
#include "train/distributed.h"
#include "train/flat_adamw.h"
#include "train/state.h"

namespace tulip {

struct StepOutcome {
  double loss = 0;        // this micro-step's loss (unscaled)
  bool boundary = false;  // an optimizer step ended here
};

class TrainStep {
 public:
  // autocast: the loss under autocast on the input's device (fp16 on CUDA,
  // with the scaler's loss scaling; bf16 on the CPU).
  TrainStep(Network& net, FlatAdamW& optimizer, LossScaler& scaler, Distributed& dist, int accum_iter, bool autocast);

  // Micro-step `index` of the epoch (a boundary when index + 1 is a multiple
  // of accum_iter). DataError when the loss is not finite.
  StepOutcome run(const torch::Tensor& input, const torch::Tensor& target, int64_t index);

 private:
  torch::Tensor loss_of(const torch::Tensor& input, const torch::Tensor& target);
  void optimizer_step();

  Network& net_;
  FlatAdamW& optimizer_;
  LossScaler& scaler_;
  Distributed& dist_;
  int accum_iter_;
  bool autocast_;
};

}  // namespace tulip
