#include "infer/mc_dropout.h"

#include <string>

#include "util/error.h"

namespace tulip {

torch::Tensor run_network(Network net, const torch::Tensor& input) {
  torch::NoGradGuard no_grad;
  return net->forward(input);
}

torch::Tensor run_network(FastTulip& net, const torch::Tensor& input) {
  torch::NoGradGuard no_grad;
  return net.forward(input);
}

torch::Tensor run_network(FastLidarSr& net, const torch::Tensor& input) { return net.forward(input); }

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
// MC sampling on for a scope, the previous setting restored after.
bool mc_of(Network& n) { return n->mc_dropout(); }
void set_mc_of(Network& n, bool on) { n->set_mc_dropout(on); }
bool log_of(Network& n) { return n->log_transform(); }
bool mc_of(FastTulip& n) { return n.mc(); }
void set_mc_of(FastTulip& n, bool on) { n.set_mc(on); }
bool log_of(FastTulip& n) { return n.config().log_transform; }
bool mc_of(FastLidarSr& n) { return n.net()->mc_dropout(); }
void set_mc_of(FastLidarSr& n, bool on) { n.net()->set_mc_dropout(on); }
bool log_of(FastLidarSr& n) { return n.net()->log_transform(); }

template <class Net>
McResult mc_dropout_with(Net& net, const torch::Tensor& input, int passes, int mc_batch, const BeforeCall& before_call) {
  if (passes < 1) throw UsageError("Monte-Carlo dropout needs at least 1 pass, got " + std::to_string(passes));
  if (mc_batch < 1) throw UsageError("MC passes per network call must be >= 1, got " + std::to_string(mc_batch));
  if (input.dim() != 4 || input.size(0) != 1) throw UsageError("mc_dropout takes one input (1 x C x h x W)");
  const bool before = mc_of(net);
  set_mc_of(net, true);
  struct Restore {
    Net& n;
    bool b;
    ~Restore() { set_mc_of(n, b); }
  } restore{net, before};
  const bool log = log_of(net);
  McAccumulator acc;
  McResult r;
  for (int done = 0; done < passes; done += mc_batch) {
    const int64_t k = std::min(mc_batch, passes - done);
    if (before_call) before_call();
    auto out = to_normalized(run_network(net, input.expand({k, -1, -1, -1}).contiguous()), log);
    acc.add(out);
    ++r.calls;
  }
  r.passes = acc.count();
  r.mean = acc.mean().to(torch::kCPU);
  r.sigma = acc.sigma().to(torch::kCPU);
  return r;
}
}  // namespace

McResult mc_dropout(Network net, const torch::Tensor& input, int passes, int mc_batch, const BeforeCall& before_call) {
  return mc_dropout_with(net, input, passes, mc_batch, before_call);
}

McResult mc_dropout(FastTulip& net, const torch::Tensor& input, int passes, int mc_batch, const BeforeCall& before_call) {
  return mc_dropout_with(net, input, passes, mc_batch, before_call);
}

McResult mc_dropout(FastLidarSr& net, const torch::Tensor& input, int passes, int mc_batch, const BeforeCall& before_call) {
  return mc_dropout_with(net, input, passes, mc_batch, before_call);
}

torch::Tensor mc_threshold(const torch::Tensor& mean, const torch::Tensor& sigma, double lambda) {
  return torch::where(sigma < mean * lambda, mean, torch::zeros_like(mean));
}

SeededGenerator::SeededGenerator(const torch::Device& device, uint64_t seed)
    : generator_(at::globalContext().defaultGenerator(device)) {
  std::lock_guard<std::mutex> lock(generator_.mutex());
  saved_ = generator_.get_state();
  generator_.set_current_seed(seed);
}

SeededGenerator::~SeededGenerator() {
  std::lock_guard<std::mutex> lock(generator_.mutex());
  generator_.set_state(saved_);
}

}  // namespace tulip
