#include "infer/mc_dropout.h"

#include <string>

#include "util/error.h"

namespace tulip {

torch::Tensor run_network(TulipNet& net, const torch::Tensor& input) {
  torch::NoGradGuard no_grad;
  return net->forward(input);
}

torch::Tensor to_normalized(const torch::Tensor& output, bool log_transform) {
  return log_transform ? torch::expm1(output) : output;
}

void McAccumulator::add(const torch::Tensor& passes) {
  auto x = passes.to(torch::kFloat64);
  const int64_t k = x.size(0);
  auto mb = x.mean(0);
  auto m2b = (x - mb).pow(2).sum(0);
  if (n_ == 0) {
    mean_ = mb;
    m2_ = m2b;
  } else {
    const double n = double(n_), nk = double(n_ + k);
    auto delta = mb - mean_;
    mean_ = mean_ + delta * (double(k) / nk);
    m2_ = m2_ + m2b + delta.pow(2) * (n * double(k) / nk);
  }
  n_ += k;
}

torch::Tensor McAccumulator::mean() const { return mean_.to(torch::kFloat32); }

torch::Tensor McAccumulator::sigma() const {
  if (n_ < 2) return torch::zeros_like(mean_, mean_.options().dtype(torch::kFloat32));
  return (m2_ / double(n_ - 1)).clamp_min(0).sqrt().to(torch::kFloat32);
}

namespace {
// Sets MC sampling for a scope and restores the previous setting.
struct McScope {
  TulipNet& net;
  bool before;
  explicit McScope(TulipNet& n) : net(n), before(n->mc_dropout()) { net->set_mc_dropout(true); }
  ~McScope() { net->set_mc_dropout(before); }
};
}  // namespace

McResult mc_dropout(TulipNet& net, const torch::Tensor& input, int passes, int mc_batch) {
  if (passes < 1) throw UsageError("Monte-Carlo dropout needs at least 1 pass, got " + std::to_string(passes));
  if (mc_batch < 1) throw UsageError("--mc-batch must be at least 1, got " + std::to_string(mc_batch));
  if (input.dim() != 4 || input.size(0) != 1) throw UsageError("mc_dropout takes one input (1 x C x h x W)");
  McScope scope(net);
  const bool log = net->config().log_transform;
  McAccumulator acc;
  McResult r;
  for (int done = 0; done < passes; done += mc_batch) {
    const int64_t k = std::min(mc_batch, passes - done);
    auto out = to_normalized(run_network(net, input.expand({k, -1, -1, -1}).contiguous()), log);
    acc.add(out);
    ++r.calls;
  }
  r.passes = acc.count();
  r.mean = acc.mean().to(torch::kCPU);
  r.sigma = acc.sigma().to(torch::kCPU);
  return r;
}

torch::Tensor mc_threshold(const torch::Tensor& mean, const torch::Tensor& sigma, double lambda) {
  return torch::where(sigma < mean * lambda, mean, torch::zeros_like(mean));
}

}  // namespace tulip
