#include "infer/fast_iln.h"

#include <ATen/Parallel.h>

#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "infer/conv_ops.h"
#include "infer/engine_ops.h"
#include "infer/kernels/attention.h"
#include "util/error.h"

namespace tulip {

namespace {

using torch::Tensor;

constexpr int64_t kTokens = 4;           // neighbours a query attends over
constexpr int64_t kQueryChunk = 16384;   // query tokens (queries x batch) per pass: bounds memory
constexpr double kEps = 1e-5;            // torch::nn::LayerNorm's default

struct Layer {
  int64_t heads = 0;
  Tensor ln1_w, ln1_b, proj_b, ln2_w, ln2_b, fc1_b, fc2_b;
  GemmWeight qkv_wt, proj_wt, fc1_wt, fc2_wt;  // q's columns pre-scaled by 1/sqrt(head width)
};

}  // namespace

struct FastIln::Impl {
  IlnNet net{nullptr};
  Precision precision = Precision::fp32;  // resolved
  bool ok = false;
  std::vector<GemmWeight> pe_wt;  // the offset embedding's three linear layers
  std::vector<Tensor> pe_b;
  std::vector<Layer> layers;
  Tensor head_ln_w, head_ln_b, head_w, head_b, zero_bias;
  ConvPlan head_conv, body_conv;               // the EDSR encoder, channels-last
  std::vector<std::array<ConvPlan, 2>> body;   // its ResBlocks

  void plan();
  void plan_encoder();
  Tensor encode(const Tensor& x) const;
  Tensor param(const std::string& name) const;
  Layer plan_layer(int64_t i) const;
  Tensor embed_offsets(const Tensor& offset) const;
  void run_layer(Tensor& z, const Layer& l) const;
  Tensor interpolate(const Tensor& rows, const Tensor& x, const QueryNeighbours& q) const;
};

Tensor FastIln::Impl::param(const std::string& name) const {
  const auto params = net->named_parameters();
  const Tensor* p = params.find(name);
  if (!p) throw DataError("fast ILN: the network has no weight '" + name + "'");
  return p->detach().clone();
}

Layer FastIln::Impl::plan_layer(int64_t i) const {
  const std::string p = "layers." + std::to_string(i) + ".";
  const bool bf16 = precision == Precision::bf16;
  Layer l;
  l.heads = net->config().heads;
  Tensor qkv = param(p + "qkv.weight");  // 3D x D, rows q | k | v
  const int64_t d = qkv.size(1);
  qkv.narrow(0, 0, d).mul_(1.0 / std::sqrt(double(d / l.heads)));
  l.qkv_wt = gemm_weight(qkv, bf16);
  l.proj_wt = gemm_weight(param(p + "proj.weight"), bf16);
  l.fc1_wt = gemm_weight(param(p + "fc1.weight"), bf16);
  l.fc2_wt = gemm_weight(param(p + "fc2.weight"), bf16);
  l.ln1_w = param(p + "norm1.weight"), l.ln1_b = param(p + "norm1.bias");
  l.ln2_w = param(p + "norm2.weight"), l.ln2_b = param(p + "norm2.bias");
  l.proj_b = param(p + "proj.bias"), l.fc1_b = param(p + "fc1.bias"), l.fc2_b = param(p + "fc2.bias");
  return l;
}

// A CPU float32 snapshot of the weights; the plain path stays for others.
void FastIln::Impl::plan() {
  ok = false;
  for (const auto& p : net->parameters())
    if (!p.device().is_cpu() || p.scalar_type() != torch::kFloat) return;
  // The offsets' embedding is 5% of the work, with a 2-wide input: fp32.
  pe_wt.clear(), pe_b.clear();
  for (const char* k : {"0", "2", "4"}) {
    pe_wt.push_back(gemm_weight(param(std::string("pos_embedding.") + k + ".weight"), false));
    pe_b.push_back(param(std::string("pos_embedding.") + k + ".bias"));
  }
  layers.clear();
  for (int64_t i = 0; i < net->config().depth; ++i) layers.push_back(plan_layer(i));
  head_ln_w = param("head_norm.weight"), head_ln_b = param("head_norm.bias");
  head_w = param("weight_head.weight").reshape({-1}), head_b = param("weight_head.bias");
  zero_bias = torch::zeros({net->config().heads, kTokens, kTokens});
  plan_encoder();
  ok = true;
}

void FastIln::Impl::plan_encoder() {
  const torch::ScalarType t = precision == Precision::bf16 ? torch::kBFloat16 : torch::kFloat;
  head_conv = plan_conv(net->head_conv->conv, nullptr, t);
  body_conv = plan_conv(net->body_conv->conv, nullptr, t);
  body.clear();
  for (const auto& m : *net->body) {
    const auto b = std::dynamic_pointer_cast<ResBlockImpl>(m);
    body.push_back({plan_conv(b->conv1->conv, nullptr, t), plan_conv(b->conv2->conv, nullptr, t)});
  }
}

// IlnNetImpl::encode on channels-last tensors: B x 1 x h x w -> B x hw x D
// float32 (channels-last memory is already one row of D per pixel).
Tensor FastIln::Impl::encode(const Tensor& x) const {
  auto range_conv = [](const Tensor& h, const ConvPlan& p) { return run_conv(pad_replicate_rows_wrap_cols(h, 1, 1), p); };
  const Tensor f = range_conv(to_channels_last(x * 2 - 1, head_conv.bias.scalar_type()), head_conv);
  Tensor r = f;
  for (const auto& b : body) r = range_conv(range_conv(r, b[0]).relu_(), b[1]).add_(r);
  const Tensor e = range_conv(r, body_conv).add_(f).to(torch::kFloat);
  return e.permute({0, 2, 3, 1}).reshape({x.size(0), x.size(2) * x.size(3), e.size(1)});
}

Tensor FastIln::Impl::embed_offsets(const Tensor& offset) const {
  Tensor e = offset.reshape({-1, 2}).contiguous();
  for (size_t i = 0; i < pe_wt.size(); ++i) {
    e = linear(e, pe_wt[i], pe_b[i]);
    if (i + 1 < pe_wt.size()) e.relu_();
  }
  return e;
}

void FastIln::Impl::run_layer(Tensor& z, const Layer& l) const {
  const int64_t rows = z.size(0), d = z.size(1), queries = rows / kTokens;
  const Tensor qkv = linear(torch::layer_norm(z, {d}, l.ln1_w, l.ln1_b, kEps), l.qkv_wt, Tensor());
  Tensor o = torch::empty({rows, d});
  kernels::AttnArgs a{qkv.data_ptr<float>(), zero_bias.data_ptr<float>(), nullptr, nullptr, 1.f, o.data_ptr<float>(),
                      kTokens, d, l.heads, d / l.heads, 1};
  at::parallel_for(0, queries * l.heads, 256, [&](int64_t lo, int64_t hi) { kernels::run_attention(a, lo, hi); });
  z.add_(linear(o, l.proj_wt, l.proj_b));
  const Tensor h = gelu_(linear(torch::layer_norm(z, {d}, l.ln2_w, l.ln2_b, kEps), l.fc1_wt, l.fc1_b));
  z.add_(linear(h, l.fc2_wt, l.fc2_b));
}

// rows: B x (h*w) x D encoder features; x: B x 1 x h x w -> B x Q.
Tensor FastIln::Impl::interpolate(const Tensor& rows, const Tensor& x, const QueryNeighbours& q) const {
  const int64_t B = rows.size(0), D = rows.size(2), Q = q.index.size(0), T = Q * kTokens;
  const Tensor idx = q.index.reshape({-1});
  Tensor z = torch::empty({B, T, D});
  for (int64_t b = 0; b < B; ++b) {
    Tensor zb = z[b];
    torch::index_select_out(zb, rows[b], 0, idx);
  }
  z.add_(embed_offsets(q.offset));
  z = z.view({B * T, D});
  for (const Layer& l : layers) run_layer(z, l);
  const Tensor logit = torch::mv(torch::layer_norm(z, {D}, head_ln_w, head_ln_b, kEps), head_w).add_(head_b);
  const Tensor w = torch::softmax(logit.view({B * Q, kTokens}), 1);
  const Tensor r = x.flatten(1).index_select(1, idx).reshape({B * Q, kTokens});
  return (w * r).sum(1).reshape({B, Q});
}

FastIln::FastIln(IlnNet net, Precision precision) : impl_(std::make_unique<Impl>()) {
  impl_->net = std::move(net);
  set_precision(precision);
}
FastIln::~FastIln() = default;
FastIln::FastIln(FastIln&&) noexcept = default;
FastIln& FastIln::operator=(FastIln&&) noexcept = default;

torch::Tensor FastIln::forward(const torch::Tensor& x) {
  Impl& m = *impl_;
  torch::NoGradGuard no_grad;
  if (!m.ok || !x.device().is_cpu() || x.scalar_type() != torch::kFloat || m.net->mc_dropout()) return m.net->forward(x);
  const IlnConfig& cfg = m.net->config();
  if (x.dim() != 4 || x.size(1) != 1 || x.size(2) != cfg.img_size[0] || x.size(3) != cfg.img_size[1])
    throw UsageError("network input must be B x 1 x " + size_text(cfg.img_size) + ", got " + dims_text(x));
  const Tensor xc = x.contiguous();
  const Tensor rows = m.encode(xc);  // B x hw x D
  const auto [qr, qc] = output_positions(cfg.img_size, cfg.target_img_size);
  const int64_t chunk = std::max<int64_t>(1, kQueryChunk / x.size(0));
  std::vector<Tensor> parts;
  for (int64_t s = 0; s < qr.size(0); s += chunk) {
    const int64_t n = std::min(chunk, qr.size(0) - s);
    parts.push_back(m.interpolate(rows, xc, query_neighbours(qr.narrow(0, s, n), qc.narrow(0, s, n), cfg.img_size)));
  }
  return torch::cat(parts, 1).reshape({x.size(0), 1, cfg.target_img_size[0], cfg.target_img_size[1]});
}

void FastIln::set_precision(Precision p) {
  impl_->precision = resolve_precision(p);
  impl_->plan();
}
Precision FastIln::precision() const { return impl_->precision; }
bool FastIln::accelerated() const { return impl_->ok; }
void FastIln::refresh() { impl_->plan(); }
IlnNet FastIln::net() const { return impl_->net; }

}  // namespace tulip
