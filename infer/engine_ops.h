// Tensor operations the fast inference engines share (FastTulip, FastIln):
// linear layers whose weights are planned once, fp32 or bf16, run through
// the GEMM kernels. CPU float32 tensors only.
#pragma once
#include <torch/torch.h>

#include <memory>

#include "infer/kernels/gemm.h"

namespace tulip {

// A linear layer's K x N weight (transposed from torch's N x K): fp32, or
// only its bf16 copy.
struct GemmWeight {
  torch::Tensor f32;  // empty when bf16 holds the weight
  std::shared_ptr<kernels::Bf16Matrix> bf16;
  int64_t cols() const { return bf16 ? bf16->cols() : f32.size(1); }
};

// torch's N x K weight planned as K x N, in bf16 when `bf16`.
GemmWeight gemm_weight(const torch::Tensor& w, bool bf16);

// out (M x N) = x (M x K) @ W (K x N) + beta * out, in the weight's precision.
void gemm_into(const torch::Tensor& x, const GemmWeight& w, torch::Tensor& out, float beta);

// x @ W + b (b may be undefined): a fresh M x N tensor.
torch::Tensor linear(const torch::Tensor& x, const GemmWeight& w, const torch::Tensor& b);

// GELU in place (torch's exact erf form); returns x.
torch::Tensor gelu_(torch::Tensor x);

// Dropout in place at rate p on a contiguous (any memory format) float32 or
// bfloat16 tensor: kept elements scaled by 1 / (1 - p). The mask's seed is
// drawn from LibTorch's default CPU generator, so a seeded generator gives
// the same masks. Returns x.
torch::Tensor dropout_(torch::Tensor x, double p);

}  // namespace tulip
