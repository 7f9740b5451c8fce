// FastTulip: the inference engine of a TulipNet built from the
// network's state dict (the reference's names) and its ModelConfig only.
//
//   TulipNet net = load_tulip(ckpt, "", torch::kCPU);
//   FastTulip fast(net);
//   torch::Tensor y = fast.forward(x);   // B x in_chans x h x W -> B x 1 x Ht x Wt
//   fast.set_mc(true);                   // Monte-Carlo dropout: Dropout and DropPath sample
//
// What it does differently from the module-by-module path (same function):
// - tokens stay as a (B*L) x C matrix in the order the next window attention
//   wants: window partition, cyclic shift, un-partition, roll back, the patch
//   merging concat, the unmerging pixel shuffle and the skip concat are index
//   maps computed once, applied as one row gather between blocks;
// - the patch embedding is an im2col gather (circular padding folded into it)
//   and one GEMM; the skip concat + linear is two GEMMs into one output;
// - window attention is one fused kernel per (window, head) reading q, k, v
//   straight out of the qkv GEMM (q scale folded into the weights), with the
//   relative-position bias gathered once and the shift masks built once;
// - the head is a GEMM over chunks of tokens followed by LeakyReLU and the
//   folded decoder_pred dot product, written straight into the output image
//   (no pixel-shuffle copy, the C x Ht x Wt intermediate never exists).
//
// Precision: fp32 (the default; equal to the plain path to float rounding),
// or bf16 GEMMs with fp32 accumulation (weights rounded to bf16 once, the
// GEMM inputs per call); LayerNorm, softmax, GELU, attention, residuals,
// the patch embedding and the head stay fp32. In bf16 a Swin block's
// LayerNorms write bf16 rows straight for the next product, and the
// products add their bias, apply GELU or add the residual in their own pass. set_precision(auto) picks bf16 where the CPU
// has native bf16 (AVX512_BF16, AMX) and this build has oneDNN.
//
// The weights are a snapshot taken at construction (refresh() re-reads them).
// Non-CPU or non-float32 networks fall back to the plain path (net->forward).
#pragma once
#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "model/config.h"
#include "model/tulip.h"

namespace tulip {

enum class Precision { automatic, fp32, bf16 };
// "auto" | "fp32" | "bf16"; UsageError otherwise.
Precision parse_precision(const std::string& s);
std::string precision_name(Precision p);
// automatic -> bf16 where native, else fp32; bf16 without oneDNN is a UsageError.
Precision resolve_precision(Precision p);

class FastTulip {
 public:
  // Reads the net's weights once, in `precision` (resolved as set_precision does).
  explicit FastTulip(TulipNet net, Precision precision = Precision::fp32);
  ~FastTulip();
  FastTulip(FastTulip&&) noexcept;
  FastTulip& operator=(FastTulip&&) noexcept;

  // B x in_chans x h x W (any device; CPU float32 takes the fast path) ->
  // B x 1 x Ht x Wt on the input's device. No autograd. UsageError on a wrong shape.
  torch::Tensor forward(const torch::Tensor& x);
  // The plain module-by-module forward (the reference for tests), with the
  // same MC setting; restores the net's own MC flag.
  torch::Tensor forward_plain(const torch::Tensor& x);

  // Monte-Carlo dropout: Dropout (drop_rate, attn_drop_rate) and DropPath
  // (per sample of the batch) sample from torch's global generator.
  void set_mc(bool on) { mc_ = on; }
  bool mc() const { return mc_; }

  // Resolves `p` and re-reads the weights in it; precision() is fp32 or bf16.
  void set_precision(Precision p);
  Precision precision() const;

  // True when forward() runs the fast CPU path (false: plain fallback).
  bool accelerated() const;
  // Re-reads the weights from the net (after training or loading).
  void refresh();

  const ModelConfig& config() const;
  TulipNet& net() { return net_; }

  // Multiply-adds of one forward pass of one sample x 2 (GFLOP counting):
  // the GEMMs and the attention products.
  double flops_per_sample() const;

  // Wall seconds per phase of forward() (embed, encN blocks/merge, decN
  // skip/blocks/up, head), summed over the calls since set_profiling(true).
  void set_profiling(bool on);
  std::vector<std::pair<std::string, double>> profile() const;

 private:
  struct Impl;
  TulipNet net_{nullptr};
  std::unique_ptr<Impl> impl_;
  bool mc_ = false;
};

}  // namespace tulip
