#include "infer/conv_ops.h"

#include <ATen/Parallel.h>

#include <string>
#include <utility>

#include "infer/kernels/layout.h"
#include "util/error.h"

namespace tulip {

namespace {

using torch::Tensor;

// Eval-mode batch norm as a per-channel scale and shift (none: 1 and 0).
std::pair<Tensor, Tensor> bn_affine(const torch::nn::BatchNorm2d& bn, int64_t channels) {
  if (!bn) return {torch::ones({channels}), torch::zeros({channels})};
  const Tensor inv = torch::rsqrt(bn->running_var.detach().to(torch::kFloat) + bn->options.eps());
  const Tensor gamma = bn->weight.defined() ? bn->weight.detach() : torch::ones({channels});
  const Tensor beta = bn->bias.defined() ? bn->bias.detach() : torch::zeros({channels});
  const Tensor scale = gamma * inv;
  return {scale, beta - bn->running_mean.detach() * scale};
}

Tensor bias_or_zero(const Tensor& b, int64_t n) { return b.defined() ? b.detach() : torch::zeros({n}); }

constexpr int64_t kMaxWeightPart = int64_t(6) << 20;  // elements: 24 MiB in fp32

// Input-channel parts: the given inputs' channels, else halves until each part is small.
std::vector<int64_t> weight_parts(const Tensor& w, const std::vector<int64_t>& inputs) {
  if (!inputs.empty()) {
    int64_t total = 0;
    for (int64_t c : inputs) total += c;
    if (total != w.size(1))
      throw UsageError("fast convolutions: the inputs' channels add up to " + std::to_string(total) +
                       ", the weight takes " + std::to_string(w.size(1)));
    return inputs;
  }
  int64_t parts = 1;
  while (w.numel() / parts > kMaxWeightPart && w.size(1) % (2 * parts) == 0) parts *= 2;
  return std::vector<int64_t>(size_t(parts), w.size(1) / parts);
}

ConvPlan finish(Tensor w, Tensor b, torch::ScalarType dtype, const std::vector<int64_t>& inputs = {}) {
  ConvPlan p;
  // One input channel: LibTorch's direct kernel (about 30x oneDNN's channels-last one here).
  const auto format = w.size(1) == 1 ? at::MemoryFormat::Contiguous : at::MemoryFormat::ChannelsLast;
  int64_t from = 0;
  for (int64_t c : weight_parts(w, inputs)) {
    p.weight.push_back(w.narrow(1, from, c).to(dtype).contiguous(format));
    from += c;
  }
  p.bias = b.to(dtype).contiguous();
  return p;
}

// The products of every input with its weight part, summed.
Tensor convolve(const std::vector<Tensor>& xs, const ConvPlan& p) {
  if (xs.size() != p.weight.size())
    throw UsageError("fast convolutions: " + std::to_string(xs.size()) + " inputs for " +
                     std::to_string(p.weight.size()) + " weight parts");
  const std::vector<int64_t> pad{p.pad_h, p.pad_w};
  Tensor y = torch::conv2d(xs[0], p.weight[0], p.bias, 1, pad);
  for (size_t i = 1; i < xs.size(); ++i) y.add_(torch::conv2d(xs[i], p.weight[i], {}, 1, pad));
  return y;
}

// The transposed kernel's tap that phase r of an output takes from input
// offset d (stride 2: outputs 2m + r read inputs m + d), or -1.
int64_t transposed_tap(int64_t stride, int64_t r, int64_t d) {
  if (stride == 1) return 2 - d;  // a plain convolution with the kernel flipped
  const int64_t k = r + 1 - 2 * d;
  return k >= 0 && k <= 2 ? k : -1;
}

void check_transposed(const torch::nn::detail::ConvNdOptions<2>& o) {
  const auto* pad = c10::get_if<torch::ExpandingArray<2>>(&o.padding());
  bool ok = pad && o.kernel_size()->at(0) == 3 && o.kernel_size()->at(1) == 3 && o.groups() == 1 &&
            o.dilation()->at(0) == 1 && o.dilation()->at(1) == 1;
  for (int a = 0; a < 2; ++a) {
    const int64_t s = o.stride()->at(a);
    ok = ok && (s == 1 || s == 2) && (*pad)->at(a) == 1 && o.output_padding()->at(a) == s - 1;
  }
  if (!ok) throw UsageError("fast convolutions: only 3x3 transposed convolutions of padding 1, stride 1 or 2 and "
                            "output padding stride - 1 are planned");
}

}  // namespace

ConvPlan plan_conv(const torch::nn::Conv2d& conv, const torch::nn::BatchNorm2d& bn, torch::ScalarType dtype,
                   const std::vector<int64_t>& inputs) {
  const auto& o = conv->options;
  const auto* pad = c10::get_if<torch::ExpandingArray<2>>(&o.padding());
  if (!pad || o.groups() != 1 || o.stride()->at(0) != 1 || o.stride()->at(1) != 1 || o.dilation()->at(0) != 1 ||
      o.dilation()->at(1) != 1 || !c10::holds_alternative<torch::enumtype::kZeros>(o.padding_mode()))
    throw UsageError("fast convolutions: only stride-1, zero-padded, ungrouped convolutions are planned");
  const int64_t out = o.out_channels();
  const auto [scale, shift] = bn_affine(bn, out);
  ConvPlan p = finish(conv->weight.detach() * scale.view({-1, 1, 1, 1}), bias_or_zero(conv->bias, out) * scale + shift,
                      dtype, inputs);
  p.pad_h = (*pad)->at(0), p.pad_w = (*pad)->at(1);
  return p;
}

ConvPlan plan_transposed_conv(const torch::nn::ConvTranspose2d& conv, const torch::nn::BatchNorm2d& bn,
                              torch::ScalarType dtype) {
  const auto& o = conv->options;
  check_transposed(o);
  const int64_t in = o.in_channels(), out = o.out_channels(), sh = o.stride()->at(0), sw = o.stride()->at(1);
  const int64_t th = sh == 2 ? 2 : 3, tw = sw == 2 ? 2 : 3;  // taps per axis
  const auto [scale, shift] = bn_affine(bn, out);
  const Tensor w = conv->weight.detach();  // in x out x 3 x 3
  Tensor planned = torch::zeros({sh * sw * out, in, th, tw});
  for (int64_t rh = 0; rh < sh; ++rh)
    for (int64_t rw = 0; rw < sw; ++rw) {
      Tensor phase = planned.narrow(0, (rh * sw + rw) * out, out);
      for (int64_t dh = 0; dh < th; ++dh)
        for (int64_t dw = 0; dw < tw; ++dw) {
          const int64_t kh = transposed_tap(sh, rh, dh), kw = transposed_tap(sw, rw, dw);
          if (kh >= 0 && kw >= 0) phase.select(3, dw).select(2, dh).copy_(w.select(3, kw).select(2, kh).t());
        }
    }
  planned.mul_(scale.repeat({sh * sw}).view({-1, 1, 1, 1}));
  ConvPlan p = finish(planned, (bias_or_zero(conv->bias, out) * scale + shift).repeat({sh * sw}), dtype);
  p.pad_h = 1, p.pad_w = 1;
  p.phase_h = sh, p.phase_w = sw;
  p.skip_h = sh == 2 ? 1 : 0, p.skip_w = sw == 2 ? 1 : 0;
  return p;
}

torch::Tensor run_conv(const torch::Tensor& x, const ConvPlan& p) {
  std::vector<Tensor> xs;
  int64_t from = 0;
  for (const Tensor& w : p.weight) {
    xs.push_back(p.weight.size() == 1 ? x : x.narrow(1, from, w.size(1)).contiguous(at::MemoryFormat::ChannelsLast));
    from += w.size(1);
  }
  return run_conv(xs, p);
}

torch::Tensor run_conv(const std::vector<torch::Tensor>& xs, const ConvPlan& p) {
  const Tensor y = convolve(xs, p).contiguous(at::MemoryFormat::ChannelsLast);
  if (p.phase_h * p.phase_w == 1) return y;
  const int64_t B = xs[0].size(0), H = xs[0].size(2), W = xs[0].size(3), C = p.out_channels();
  const kernels::PhaseLayout l{y.size(2), y.size(3), H, W, C, p.phase_h, p.phase_w, p.skip_h, p.skip_w};
  Tensor out = torch::empty({B, C, H * p.phase_h, W * p.phase_w}, y.options().memory_format(at::MemoryFormat::ChannelsLast));
  const void* s = y.data_ptr();
  void* d = out.data_ptr();
  at::parallel_for(0, B * H * p.phase_h, 4, [&](int64_t lo, int64_t hi) {
    kernels::interleave_phases(s, d, l, y.element_size(), lo, hi);
  });
  return out;
}

torch::Tensor to_channels_last(const torch::Tensor& x, torch::ScalarType dtype) {
  return x.to(dtype).contiguous(at::MemoryFormat::ChannelsLast);
}

torch::Tensor pad_replicate_rows_wrap_cols(const torch::Tensor& x, int64_t ph, int64_t pw) {
  const int64_t B = x.size(0), C = x.size(1), H = x.size(2), W = x.size(3);
  if (ph > H || pw > W) throw UsageError("padding larger than the image");
  const Tensor src = x.contiguous(at::MemoryFormat::ChannelsLast);
  Tensor dst = torch::empty({B, C, H + 2 * ph, W + 2 * pw}, x.options().memory_format(at::MemoryFormat::ChannelsLast));
  const void* s = src.data_ptr();
  void* d = dst.data_ptr();
  const size_t elem = src.element_size();
  at::parallel_for(0, B * (H + 2 * ph), 8, [&](int64_t lo, int64_t hi) {
    kernels::pad_replicate_rows_wrap_cols(s, d, H, W, C, elem, ph, pw, lo, hi);
  });
  return dst;
}

}  // namespace tulip
