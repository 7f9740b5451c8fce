#include "infer/fast_lidarsr.h"

#include <array>
#include <vector>

#include "infer/conv_ops.h"
#include "infer/engine_ops.h"
#include "util/error.h"

namespace tulip {

namespace {
using torch::Tensor;
using Block = std::array<ConvPlan, 2>;  // a ConvBlock's two convolutions, batch norm folded
}  // namespace

struct FastLidarSr::Impl {
  LidarSrNet net{nullptr};
  Precision precision = Precision::fp32;  // resolved
  bool ok = false;
  std::vector<ConvPlan> rows_up, up;
  std::vector<Block> down, fuse;
  ConvPlan head;

  torch::ScalarType dtype() const { return precision == Precision::bf16 ? torch::kBFloat16 : torch::kFloat; }
  void plan();
  Tensor drop(const Tensor& x) const;
  Tensor unet(Tensor x) const;
};

void FastLidarSr::Impl::plan() {
  ok = false;
  for (const auto& p : net->parameters())
    if (!p.device().is_cpu() || p.scalar_type() != torch::kFloat) return;
  const torch::ScalarType t = dtype();
  rows_up.clear(), up.clear(), down.clear(), fuse.clear();
  auto upconv = [&](const std::shared_ptr<torch::nn::Module>& m) {
    const auto u = std::dynamic_pointer_cast<UpConvImpl>(m);
    return plan_transposed_conv(u->conv, u->bn, t);
  };
  // A fusing block's input is the up-convolution's output and the skip, taken as two.
  auto block = [&](const std::shared_ptr<torch::nn::Module>& m, bool fusing) {
    const auto b = std::dynamic_pointer_cast<ConvBlockImpl>(m);
    const int64_t half = b->conv1->options.in_channels() / 2;
    return Block{plan_conv(b->conv1, b->bn1, t, fusing ? std::vector<int64_t>{half, half} : std::vector<int64_t>{}),
                 plan_conv(b->conv2, b->bn2, t)};
  };
  for (const auto& m : *net->rows_up) rows_up.push_back(upconv(m));
  for (const auto& m : *net->up) up.push_back(upconv(m));
  for (const auto& m : *net->down) down.push_back(block(m, false));
  for (const auto& m : *net->fuse) fuse.push_back(block(m, true));
  head = plan_conv(net->head, nullptr, t);
  ok = true;
}

Tensor FastLidarSr::Impl::drop(const Tensor& x) const {
  const double p = net->config().dropout;
  return net->mc_dropout() && p > 0 ? dropout_(x, p) : x;
}

// The network of LidarSrNetImpl::forward on channels-last tensors. The
// concatenation of a skip is never built: the fusing convolution takes its
// two parts (dropout on each is dropout on the concatenation).
Tensor FastLidarSr::Impl::unet(Tensor x) const {
  auto conv_block = [](const std::vector<Tensor>& h, const Block& b) {
    return run_conv(run_conv(h, b[0]).relu_(), b[1]).relu_();
  };
  for (const ConvPlan& p : rows_up) x = run_conv(x, p).relu_();
  std::vector<Tensor> skips;
  for (size_t level = 0; level < down.size(); ++level) {
    x = conv_block({x}, down[level]);
    if (level + 1 < down.size()) {
      skips.push_back(x);
      x = drop(torch::avg_pool2d(x, 2));
    }
  }
  for (size_t j = 0; j < up.size(); ++j) {
    x = run_conv(x, up[j]).relu_();
    x = conv_block({drop(x), drop(skips[skips.size() - 1 - j])}, fuse[j]);
  }
  return run_conv(x, head).relu_();
}

FastLidarSr::FastLidarSr(LidarSrNet net, Precision precision) : impl_(std::make_unique<Impl>()) {
  impl_->net = std::move(net);
  set_precision(precision);
}
FastLidarSr::~FastLidarSr() = default;
FastLidarSr::FastLidarSr(FastLidarSr&&) noexcept = default;
FastLidarSr& FastLidarSr::operator=(FastLidarSr&&) noexcept = default;

torch::Tensor FastLidarSr::forward(const torch::Tensor& x) {
  Impl& m = *impl_;
  torch::NoGradGuard no_grad;
  if (!m.ok || !x.device().is_cpu() || x.scalar_type() != torch::kFloat || m.net->is_training())
    return m.net->forward(x);
  const LidarSrConfig& cfg = m.net->config();
  if (x.dim() != 4 || x.size(1) != 1 || x.size(2) != cfg.img_size[0] || x.size(3) != cfg.img_size[1])
    throw UsageError("network input must be B x 1 x " + size_text(cfg.img_size) + ", got " + dims_text(x));
  // One image at a time: a batch's level-0 tensors pass glibc's 32 MiB mmap
  // threshold, and page-faulting them in each call cost more than batching gained.
  std::vector<Tensor> out;
  for (int64_t b = 0; b < x.size(0); ++b)
    out.push_back(m.unet(to_channels_last(x.narrow(0, b, 1), m.dtype())).to(torch::kFloat));
  return torch::cat(out, 0).contiguous();
}

void FastLidarSr::set_precision(Precision p) {
  impl_->precision = resolve_precision(p);
  impl_->plan();
}
Precision FastLidarSr::precision() const { return impl_->precision; }
bool FastLidarSr::accelerated() const { return impl_->ok; }
void FastLidarSr::refresh() { impl_->plan(); }
LidarSrNet FastLidarSr::net() const { return impl_->net; }

}  // namespace tulip
