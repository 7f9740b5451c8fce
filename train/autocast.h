// Mixed precision for training steps. On CUDA: fp16 autocast (loss scaling
// is the step's job). On the CPU: bf16 autocast with fp32 master weights;
// LibTorch 1.13's CPU autocast leaves layer_norm to run on whatever it gets,
// and its kernel refuses a bf16 input beside fp32 weights, so this file adds
// layer_norm to the ops that autocast runs in fp32 (as later PyTorch does).
#pragma once
#include <torch/torch.h>

namespace tulip {

// Autocast on `device` for the scope's life (nothing when `on` is false);
// the cast-weight cache is cleared on exit, since the weights change each step.
class AutocastScope {
 public:
  AutocastScope(const torch::Device& device, bool on);
  ~AutocastScope();
  AutocastScope(const AutocastScope&) = delete;
  AutocastScope& operator=(const AutocastScope&) = delete;

 private:
  bool cuda_ = false, cpu_ = false;
  bool cpu_was_ = false;
  at::ScalarType cpu_dtype_was_ = at::kBFloat16;
};

}  // namespace tulip
