#include "model/patch.h"

namespace tulip {

namespace {
constexpr double kSlope = 0.01;  // the reference head's LeakyReLU

torch::nn::LayerNorm layer_norm(int64_t dim, double eps) {
  return torch::nn::LayerNorm(torch::nn::LayerNormOptions({dim}).eps(eps));
}

// A 1x1 convolution of B x H x W x C tokens as the linear map of channels it
// is, followed by pixel_shuffle_tokens: every tensor stays contiguous. The
// NCHW round trip made strided copies and a leaky-ReLU backward over
// mismatched layouts, a quarter of a small network's step.
torch::Tensor conv1x1_tokens(const torch::nn::Conv2dImpl& conv, const torch::Tensor& x) {
  return torch::linear(x, conv.weight.flatten(1), conv.bias);
}
}  // namespace

torch::Tensor pixel_shuffle_tokens(const torch::Tensor& y, int64_t rh, int64_t rw, bool channels_first) {
  const int64_t b = y.size(0), h = y.size(1), w = y.size(2), c = y.size(3) / (rh * rw);
  auto v = y.reshape({b, h, w, c, rh, rw});
  if (channels_first) return v.permute({0, 3, 1, 4, 2, 5}).reshape({b, c, h * rh, w * rw});
  return v.permute({0, 1, 4, 2, 5, 3}).reshape({b, h * rh, w * rw, c});
}

torch::Tensor expand_rearrange(const torch::Tensor& x, int64_t rh, int64_t rw) {
  int64_t b = x.size(0), h = x.size(1), w = x.size(2), c = x.size(3) / (rh * rw);
  return x.reshape({b, h, w, rh, rw, c}).permute({0, 1, 3, 2, 4, 5}).reshape({b, h * rh, w * rw, c});
}

PatchEmbedImpl::PatchEmbedImpl(const ModelConfig& cfg) : pad_(cfg.circular_padding ? cfg.patch_size[1] / 2 : 0) {
  auto [ph, pw] = cfg.patch_size;
  int64_t kw = cfg.circular_padding ? 2 * pw : pw;
  proj = register_module(
      "proj", torch::nn::Conv2d(torch::nn::Conv2dOptions(cfg.in_chans, cfg.embed_dim, {ph, kw}).stride({ph, pw})));
  norm = register_module("norm", layer_norm(cfg.embed_dim, cfg.layer_norm_eps));
}

torch::Tensor PatchEmbedImpl::forward(torch::Tensor x) {
  if (pad_ > 0) {
    int64_t w = x.size(3);
    x = torch::cat({x.slice(3, w - pad_, w), x, x.slice(3, 0, pad_)}, 3);
  }
  return norm(proj(x).permute({0, 2, 3, 1}));
}

PatchMergingImpl::PatchMergingImpl(int64_t dim, double eps) {
  norm = register_module("norm", layer_norm(4 * dim, eps));
  reduction = register_module("reduction", Linear(torch::nn::LinearOptions(4 * dim, 2 * dim).bias(false)));
}

torch::Tensor PatchMergingImpl::forward(const torch::Tensor& x) {
  using torch::indexing::Slice;
  auto at = [&](int64_t r, int64_t c) { return x.index({Slice(), Slice(r, torch::indexing::None, 2), Slice(c, torch::indexing::None, 2)}); };
  return reduction(norm(torch::cat({at(0, 0), at(1, 0), at(0, 1), at(1, 1)}, -1)));
}

PatchUpImpl::PatchUpImpl(int64_t dim, bool unmerging, double eps) {
  if (unmerging) {
    conv_ = register_module("expand", torch::nn::Conv2d(torch::nn::Conv2dOptions(dim, 2 * dim, 1)));
  } else {
    linear_ = register_module("expand", Linear(torch::nn::LinearOptions(dim, 2 * dim).bias(false)));
    norm_ = register_module("norm", layer_norm(dim / 2, eps));
  }
}

torch::Tensor PatchUpImpl::forward(const torch::Tensor& x) {
  if (conv_) return pixel_shuffle_tokens(conv1x1_tokens(*conv_, x), 2, 2, /*channels_first=*/false);
  return norm_(expand_rearrange(linear_(x), 2, 2));
}

PixelShuffleHeadImpl::PixelShuffleHeadImpl(int64_t dim, Size2 factors) : r_(factors) {
  conv_expand = register_module(
      "conv_expand", torch::nn::Sequential(torch::nn::Conv2d(torch::nn::Conv2dOptions(dim, dim * r_[0] * r_[1], 1)),
                                           torch::nn::LeakyReLU(torch::nn::LeakyReLUOptions().negative_slope(kSlope))));
}

torch::Tensor PixelShuffleHeadImpl::forward(const torch::Tensor& x, const torch::Tensor& pred_weight) {
  // In place: the head's largest tensor, not allocated (and page-faulted in) twice.
  auto y = conv1x1_tokens(*conv_expand[0]->as<torch::nn::Conv2d>(), x);
  torch::leaky_relu_(y, kSlope);
  // y's channels are (c, i) for sub-pixel i; spread[(c, i), j] = w[c] if i == j.
  const int64_t c = pred_weight.size(1), r = r_[0] * r_[1];
  auto spread = (pred_weight.reshape({c, 1, 1}) * torch::eye(r, pred_weight.options()).unsqueeze(0)).reshape({c * r, r});
  return pixel_shuffle_tokens(torch::matmul(y, spread), r_[0], r_[1], /*channels_first=*/true);
}

FinalPatchExpandImpl::FinalPatchExpandImpl(int64_t dim, Size2 factors, double eps) : r_(factors) {
  expand = register_module("expand",
                           Linear(torch::nn::LinearOptions(dim, dim * r_[0] * r_[1]).bias(false)));
  norm = register_module("norm", layer_norm(dim, eps));
}

torch::Tensor FinalPatchExpandImpl::forward(const torch::Tensor& x, const torch::Tensor& pred_weight) {
  auto y = norm(expand_rearrange(expand(x), r_[0], r_[1]));
  return torch::linear(y, pred_weight.flatten(1)).permute({0, 3, 1, 2});
}

}  // namespace tulip
