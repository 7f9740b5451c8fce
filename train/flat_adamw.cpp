#include "train/flat_adamw.h"

#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>

namespace tulip {

namespace {
constexpr int64_t kChunk = 1 << 16;  // floats

torch::optim::AdamWParamState* state_of(torch::optim::AdamW& optim, const torch::Tensor& p) {
  auto& st = optim.state();
  const auto key = c10::guts::to_string(p.unsafeGetTensorImpl());
  auto it = st.find(key);
  if (it == st.end()) {
    // What AdamW creates at its first step for this parameter.
    auto s = std::make_unique<torch::optim::AdamWParamState>();
    s->step(0);
    s->exp_avg(torch::zeros_like(p));
    s->exp_avg_sq(torch::zeros_like(p));
    it = st.emplace(key, std::move(s)).first;
  }
  return static_cast<torch::optim::AdamWParamState*>(it->second.get());
}

bool flattenable(torch::optim::AdamW& optim) {
  for (auto& g : optim.param_groups()) {
    if (static_cast<torch::optim::AdamWOptions&>(g.options()).amsgrad()) return false;
    const auto& ps = g.params();
    if (ps.empty()) continue;
    int64_t step = -1;
    for (auto& p : ps) {
      if (p.device() != ps[0].device() || p.scalar_type() != ps[0].scalar_type() || p.is_sparse()) return false;
      auto it = optim.state().find(c10::guts::to_string(p.unsafeGetTensorImpl()));
      const int64_t s =
          it == optim.state().end() ? 0 : static_cast<torch::optim::AdamWParamState&>(*it->second).step();
      if (step >= 0 && s != step) return false;
      step = s;
    }
  }
  return true;
}
}  // namespace

FlatAdamW::FlatAdamW(torch::optim::AdamW& optim) : optim_(optim) {
  torch::NoGradGuard no_grad;
  flat_ = flattenable(optim);
  if (!flat_) return;
  for (auto& g : optim.param_groups()) {
    Group fg;
    auto& ps = g.params();
    if (ps.empty()) {
      groups_.push_back(fg);
      continue;
    }
    int64_t total = 0;
    for (auto& p : ps) total += p.numel();
    auto opts = ps[0].options().requires_grad(false);
    fg.param = torch::empty({total}, opts);
    fg.grad = torch::zeros({total}, opts);
    fg.exp_avg = torch::empty({total}, opts);
    fg.exp_avg_sq = torch::empty({total}, opts);
    int64_t off = 0;
    for (auto& p : ps) {
      const int64_t n = p.numel();
      auto view = [&](torch::Tensor& buf) { return buf.narrow(0, off, n).view(p.sizes()); };
      auto* s = state_of(optim, p);
      view(fg.param).copy_(p);
      if (p.grad().defined()) view(fg.grad).copy_(p.grad());
      view(fg.exp_avg).copy_(s->exp_avg());
      view(fg.exp_avg_sq).copy_(s->exp_avg_sq());
      p.set_data(view(fg.param));
      p.mutable_grad() = view(fg.grad);
      s->exp_avg(view(fg.exp_avg));
      s->exp_avg_sq(view(fg.exp_avg_sq));
      fg.states.push_back(s);
      fg.step = s->step();
      off += n;
    }
    groups_.push_back(std::move(fg));
  }
}

void FlatAdamW::step() {
  if (!flat_) {
    optim_.step();
    return;
  }
  torch::NoGradGuard no_grad;
  for (size_t gi = 0; gi < groups_.size(); ++gi) {
    Group& g = groups_[gi];
    if (g.states.empty()) continue;
    const auto& o = static_cast<torch::optim::AdamWOptions&>(optim_.param_groups()[gi].options());
    // torch::optim::AdamW::step, in its order.
    ++g.step;
    for (auto* s : g.states) s->step(g.step);
    const double beta1 = std::get<0>(o.betas()), beta2 = std::get<1>(o.betas());
    const double bias_correction1 = 1 - std::pow(beta1, g.step);
    const double bias_correction2 = 1 - std::pow(beta2, g.step);
    // In chunks that stay in cache across the ops: over whole buffers each op
    // would stream them from memory (12x slower than per-parameter AdamW on
    // tulip_base's 36 MB buffers). On the CPU the threads take whole chunks,
    // each op of a chunk on one thread: one parallel region a group, not one
    // an op. A GPU's ops stay on the calling thread (its device and stream).
    const int64_t n = g.param.numel(), chunks = (n + kChunk - 1) / kChunk;
    auto update = [&](int64_t first, int64_t last) {
      torch::NoGradGuard worker_no_grad;  // grad mode is per thread
      for (int64_t off = first * kChunk; off < std::min(n, last * kChunk); off += kChunk) {
        const int64_t len = std::min(kChunk, n - off);
        auto p = g.param.narrow(0, off, len), gr = g.grad.narrow(0, off, len);
        auto m = g.exp_avg.narrow(0, off, len), v = g.exp_avg_sq.narrow(0, off, len);
        if (o.weight_decay() != 0) p.mul_(1 - o.lr() * o.weight_decay());
        m.mul_(beta1).add_(gr, 1 - beta1);
        v.mul_(beta2).addcmul_(gr, gr, 1 - beta2);
        auto denom = (v.sqrt() / std::sqrt(bias_correction2)).add_(o.eps());
        p.addcdiv_(m, denom, -o.lr() / bias_correction1);
      }
    };
    if (g.param.is_cpu())
      at::parallel_for(0, chunks, 1, update);
    else
      update(0, chunks);
  }
}

void FlatAdamW::zero_grad() {
  if (!flat_) {
    optim_.zero_grad();
    return;
  }
  for (auto& g : groups_)
    if (g.grad.defined()) g.grad.zero_();
}

std::vector<torch::Tensor> FlatAdamW::gradients() {
  std::vector<torch::Tensor> out;
  if (flat_) {
    for (auto& g : groups_)
      if (g.grad.defined()) out.push_back(g.grad);
    return out;
  }
  for (auto& g : optim_.param_groups())
    for (auto& p : g.params())
      if (p.grad().defined()) out.push_back(p.grad());
  return out;
}

}  // namespace tulip
