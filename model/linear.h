// Linear: torch::nn::Linear's parameters, names, forward and default init
// (the same draws from torch's global generator, so seeded networks are
// unchanged), whose init a SkipWeightInit guard can skip: torch's own
// Linear always draws its weights, about 0.2 s for tulip_base and 0.9 s
// for tulip_large, which a checkpoint then overwrites.
#pragma once
#include <torch/torch.h>

#include <ostream>

namespace tulip {

// While one lives on this thread, Linear and trunc_normal_ leave weights
// as they are (uninitialized or as given): for networks built only to take
// a checkpoint's weights.
class SkipWeightInit {
 public:
  SkipWeightInit();
  ~SkipWeightInit();
  SkipWeightInit(const SkipWeightInit&) = delete;
  SkipWeightInit& operator=(const SkipWeightInit&) = delete;

 private:
  bool before_;
};
bool weight_init_skipped();

class LinearImpl : public torch::nn::Cloneable<LinearImpl> {
 public:
  LinearImpl(int64_t in_features, int64_t out_features) : LinearImpl(torch::nn::LinearOptions(in_features, out_features)) {}
  explicit LinearImpl(const torch::nn::LinearOptions& options);
  void reset() override;
  void pretty_print(std::ostream& stream) const override;
  torch::Tensor forward(const torch::Tensor& input) { return torch::linear(input, weight, bias); }

  torch::nn::LinearOptions options;
  torch::Tensor weight, bias;  // bias undefined without one
};
TORCH_MODULE(Linear);

}  // namespace tulip
