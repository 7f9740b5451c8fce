// Convolutions the fast inference engines share (FastLidarSr, FastIln's
// encoder): weights planned once in channels-last layout, fp32 or bf16, batch
// norm folded in, so that LibTorch runs them through oneDNN's direct kernels.
// (Here LibTorch 1.13 runs a contiguous NCHW 3x3 convolution at about a fifth
// of the channels-last rate, and transposed convolutions on a slower path
// still: a transposed one is planned as a plain convolution whose output
// channels are the stride's phases, interleaved after.) CPU tensors only.
#pragma once
#include <torch/torch.h>

#include <vector>

namespace tulip {

struct ConvPlan {
  // The channels-last weight in the compute dtype, split along its input
  // channels where it is large (oneDNN 2.6 ran a 1024 -> 1024 3x3 convolution
  // on a 4 x 64 image at a fifth of its rate here; its two halves at the full
  // rate), and the bias.
  std::vector<torch::Tensor> weight;
  torch::Tensor bias;
  int64_t pad_h = 0, pad_w = 0;    // zero padding of the convolution
  int64_t phase_h = 1, phase_w = 1;  // > 1: a transposed convolution's stride, phases to interleave
  int64_t skip_h = 0, skip_w = 0;  // leading output rows / columns dropped before interleaving
  int64_t out_channels() const { return weight[0].size(0) / (phase_h * phase_w); }
};

// `bn` (eval statistics) may be empty. dtype: torch::kFloat or torch::kBFloat16.
// `inputs`: the channels of each input when the convolution takes the
// concatenation of several (run_conv then takes them apart, and the
// concatenation is never built).
ConvPlan plan_conv(const torch::nn::Conv2d& conv, const torch::nn::BatchNorm2d& bn, torch::ScalarType dtype,
                   const std::vector<int64_t>& inputs = {});
// 3 x 3 kernels with padding 1, stride 1 or 2 per axis and output padding
// stride - 1 (output = input x stride), as LiDAR-SR's; UsageError otherwise.
ConvPlan plan_transposed_conv(const torch::nn::ConvTranspose2d& conv, const torch::nn::BatchNorm2d& bn,
                              torch::ScalarType dtype);

// x: B x C x H x W in channels-last memory and the plan's dtype; the result likewise.
torch::Tensor run_conv(const torch::Tensor& x, const ConvPlan& p);
// The convolution of the channel concatenation of `xs`, planned with their channels as `inputs`.
torch::Tensor run_conv(const std::vector<torch::Tensor>& xs, const ConvPlan& p);
// Any layout and dtype -> channels-last in `dtype`.
torch::Tensor to_channels_last(const torch::Tensor& x, torch::ScalarType dtype);
// Rows replicated and columns wrapped by (ph, pw), channels-last in and out.
torch::Tensor pad_replicate_rows_wrap_cols(const torch::Tensor& x, int64_t ph, int64_t pw);

}  // namespace tulip
