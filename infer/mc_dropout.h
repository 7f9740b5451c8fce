// Network calls of inference: the plain forward and Monte-Carlo dropout
// (docs/reference.md, Monte-Carlo dropout; but real: Dropout and DropPath sample in every pass).
//
// MC statistics are taken on the normalized range (range / max_range, i.e.
// after expm1 when the model works in log space): the prediction is the mean
// of N passes, σ their standard deviation with N - 1 (torch.std), and a pixel
// is set to 0 where σ >= λ·mean. One pass gives σ = 0 (nothing is dropped).
// Memory is bounded by mc_batch, not N: passes run mc_batch at a time (the
// input replicated along the batch dimension; DropPath draws per sample) and
// are folded into a running mean / sum of squared deviations (Chan's
// parallel Welford update, float64).
#pragma once
#include <torch/torch.h>

#include <cstdint>
#include <functional>

#include "infer/fast_lidarsr.h"
#include "infer/fast_tulip.h"
#include "model/network.h"

namespace tulip {

// The one plain network call: network-space input B x 1 x h x W on the net's
// device -> network-space output B x 1 x H x W. No gradients. Kept alone so a
// faster inference path (fp16, TorchScript, TensorRT...) can replace it.
torch::Tensor run_network(Network net, const torch::Tensor& input);
// The same through the fast inference engine (the default for inference).
torch::Tensor run_network(FastTulip& net, const torch::Tensor& input);
torch::Tensor run_network(FastLidarSr& net, const torch::Tensor& input);

// Network space -> normalized range (expm1 when the model uses log1p).
torch::Tensor to_normalized(const torch::Tensor& output, bool log_transform);

// Running mean and σ of passes stacked along dim 0 (float64).
class McAccumulator {
 public:
  // passes: k x ... (k >= 1 samples of the same shape each call).
  void add(const torch::Tensor& passes);
  int64_t count() const { return n_; }
  torch::Tensor mean() const;   // float32
  torch::Tensor sigma() const;  // float32; N - 1 denominator, 0 when N == 1

 private:
  int64_t n_ = 0;
  torch::Tensor mean_, m2_;
};

struct McResult {
  torch::Tensor mean;    // normalized, shape of one pass (1 x H x W), CPU float32
  torch::Tensor sigma;   // same shape
  int64_t passes = 0;    // network passes run
  int64_t calls = 0;     // network calls (batches of at most mc_batch passes)
};

// N stochastic passes of one input (1 x 1 x h x W network space, on the net's
// device), mc_batch at a time. Switches MC sampling on for the call and
// restores the net's previous setting. UsageError for N < 1 or mc_batch < 1.
// `before_call` (optional) runs before each network call; what it throws
// abandons the passes and propagates.
using BeforeCall = std::function<void()>;
McResult mc_dropout(Network net, const torch::Tensor& input, int passes, int mc_batch, const BeforeCall& before_call = {});
McResult mc_dropout(FastTulip& net, const torch::Tensor& input, int passes, int mc_batch,
                    const BeforeCall& before_call = {});
McResult mc_dropout(FastLidarSr& net, const torch::Tensor& input, int passes, int mc_batch,
                    const BeforeCall& before_call = {});

// MC dropout's masks come from the default generator of the device (the
// network's dropout layers take no other). For its lifetime the generator is
// seeded with `seed`; after it, the caller's generator state is back, so a
// library call leaves the program's random stream where it was.
class SeededGenerator {
 public:
  SeededGenerator(const torch::Device& device, uint64_t seed);
  ~SeededGenerator();
  SeededGenerator(const SeededGenerator&) = delete;
  SeededGenerator& operator=(const SeededGenerator&) = delete;

 private:
  at::Generator generator_;
  torch::Tensor saved_;
};

// The decision rule: mean where σ < λ·mean, else 0.
torch::Tensor mc_threshold(const torch::Tensor& mean, const torch::Tensor& sigma, double lambda);

}  // namespace tulip
