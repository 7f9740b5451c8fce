// FastLidarSr: LiDAR-SR's inference (model/lidarsr.h) with every convolution
// planned once (infer/conv_ops.h): channels-last, batch norm folded in,
// transposed convolutions as plain ones, fp32 or bf16. MC dropout samples
// where the plain network does, at its rate (masks seeded from LibTorch's
// generator, drawn by the engine's own kernel: other masks than the plain path's).
//
//   LidarSrNet net = ...;            // e.g. from load_network
//   FastLidarSr fast(net);
//   torch::Tensor y = fast.forward(x);   // as net->forward(x)
//
// A net in training mode (batch statistics), non-CPU or non-float32 inputs
// take the plain path.
#pragma once
#include <torch/torch.h>

#include <memory>

#include "infer/fast_tulip.h"
#include "model/lidarsr.h"

namespace tulip {

class FastLidarSr {
 public:
  // Plans the net once, in `precision` (resolved as set_precision does).
  explicit FastLidarSr(LidarSrNet net, Precision precision = Precision::fp32);
  ~FastLidarSr();
  FastLidarSr(FastLidarSr&&) noexcept;
  FastLidarSr& operator=(FastLidarSr&&) noexcept;

  // B x 1 x h x W -> B x 1 x H x W, no autograd; samples dropout when the
  // net's MC dropout is on.
  torch::Tensor forward(const torch::Tensor& x);

  // Resolves `p` (auto: bf16 where native) and re-plans the weights in it.
  void set_precision(Precision p);
  Precision precision() const;
  // True when forward() takes the fast path for CPU float32 inputs.
  bool accelerated() const;
  // Re-reads the weights from the net.
  void refresh();
  LidarSrNet net() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace tulip
