// FastIln: ILN's inference (model/iln.h) with its weight transformer run by
// the fast engine's pieces: GEMMs planned once (oneDNN, fp32 or bf16), the
// four-token attention of every query and head in one kernel call, GELU in
// place; the EDSR encoder's convolutions planned channels-last (infer/conv_ops.h).
//
//   IlnNet net = ...;          // e.g. from load_network
//   FastIln fast(net);
//   torch::Tensor y = fast.forward(x);   // as net->forward(x)
//
// LibTorch runs the transformer over 65,536 queries a 64 x 1024 image as
// small GEMMs and tiny batched matmuls (4 x 8 each), at a fraction of the
// GEMM rate; this path keeps the same function. MC dropout, non-CPU and
// non-float32 inputs take the plain path.
#pragma once
#include <torch/torch.h>

#include <memory>

#include "infer/fast_tulip.h"
#include "model/iln.h"

namespace tulip {

class FastIln {
 public:
  // Plans the net once, in `precision` (resolved as set_precision does).
  explicit FastIln(IlnNet net, Precision precision = Precision::fp32);
  ~FastIln();
  FastIln(FastIln&&) noexcept;
  FastIln& operator=(FastIln&&) noexcept;

  // B x 1 x h x W -> B x 1 x H x W (the net's output size), no autograd.
  torch::Tensor forward(const torch::Tensor& x);

  // Resolves `p` (auto: bf16 where native) and re-plans the weights in it.
  void set_precision(Precision p);
  Precision precision() const;
  // True when forward() takes the fast path for CPU float32 inputs.
  bool accelerated() const;
  // Re-reads the weights from the net.
  void refresh();
  IlnNet net() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace tulip
