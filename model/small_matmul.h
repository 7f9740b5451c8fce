// Batched products of small matrices on the CPU: window attention's
// q k^T and attn v (16 tokens x head width per window and head).
// LibTorch 1.13's CPU bmm runs one GEMM call per matrix, ~1 us of overhead
// each, which made attention a large part of a small network's training step;
// this kernel runs the whole batch in one call, forward and backward.
#pragma once
#include <torch/torch.h>

namespace tulip {

// a: [..., m, k] @ b: [..., k, n] -> [..., m, n] for 3-D or 4-D tensors of
// the same leading sizes, any strides, with autograd. Runs torch::matmul
// instead off the CPU, for dtypes other than float32 and for sides over 64;
// under CPU autocast, bf16 operands of the kernel's sizes are multiplied in
// fp32 (an fp32 result).
torch::Tensor small_matmul(const torch::Tensor& a, const torch::Tensor& b);

// Off: small_matmul is torch::matmul everywhere (benchmarks compare both in
// one run). On by default; process-wide.
void set_small_matmul_enabled(bool on);

}  // namespace tulip
