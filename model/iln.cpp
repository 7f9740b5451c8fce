#include "model/iln.h"

#include <cmath>

#include "util/error.h"

namespace tulip {
namespace {

// Query tokens (queries x batch) per chunk of the weight transformer: bounds its memory.
constexpr int64_t kQueryChunk = 16384;

}  // namespace

void IlnConfig::validate() const {
  if (img_size[0] < 1 || img_size[1] < 1 || target_img_size[0] < 1 || target_img_size[1] < 1)
    throw UsageError("ILN sizes must be positive, got " + size_text(img_size) + " -> " + size_text(target_img_size));
  if (resblocks < 0 || features < 1 || depth < 0 || heads < 1 || features % heads != 0)
    throw UsageError("ILN needs features divisible by heads and non-negative depths, got features " +
                     std::to_string(features) + ", heads " + std::to_string(heads));
  // Bounded so that a checkpoint's config cannot make us allocate an absurd network (the authors': 16, 64, 2).
  if (resblocks > 64 || features > 512 || depth > 16)
    throw UsageError("ILN resblocks, features and depth must be at most 64, 512 and 16, got " +
                     std::to_string(resblocks) + ", " + std::to_string(features) + " and " + std::to_string(depth));
  if (!(dropout >= 0 && dropout < 1)) throw UsageError("ILN dropout must be in [0, 1), got " + std::to_string(dropout));
  if (train_queries < 1) throw UsageError("ILN draws at least 1 query per image, got " + std::to_string(train_queries));
}

bool IlnConfig::operator==(const IlnConfig& o) const {
  return img_size == o.img_size && target_img_size == o.target_img_size && resblocks == o.resblocks &&
         features == o.features && depth == o.depth && heads == o.heads && dropout == o.dropout &&
         train_queries == o.train_queries;
}

nlohmann::json iln_config_to_json(const IlnConfig& c) {
  return {{"img_size", c.img_size}, {"target_img_size", c.target_img_size}, {"resblocks", c.resblocks},
          {"features", c.features}, {"depth", c.depth}, {"heads", c.heads}, {"dropout", c.dropout},
          {"train_queries", c.train_queries}};
}

IlnConfig iln_config_from_json(const nlohmann::json& j, const std::string& source) {
  return read_config_object<IlnConfig>(j, source, "ILN", [](IlnConfig& c, const std::string& k, const nlohmann::json& v) {
    if (k == "img_size") c.img_size = v.get<Size2>();
    else if (k == "target_img_size") c.target_img_size = v.get<Size2>();
    else if (k == "resblocks") c.resblocks = v.get<int64_t>();
    else if (k == "features") c.features = v.get<int64_t>();
    else if (k == "depth") c.depth = v.get<int64_t>();
    else if (k == "heads") c.heads = v.get<int64_t>();
    else if (k == "dropout") c.dropout = v.get<double>();
    else if (k == "train_queries") c.train_queries = v.get<int64_t>();
    else return false;
    return true;
  });
}

RangeConvImpl::RangeConvImpl(int64_t in, int64_t out) {
  conv = register_module("conv", torch::nn::Conv2d(torch::nn::Conv2dOptions(in, out, 3)));
}

torch::Tensor RangeConvImpl::forward(const torch::Tensor& x) {
  namespace F = torch::nn::functional;
  auto p = F::pad(x, F::PadFuncOptions({0, 0, 1, 1}).mode(torch::kReplicate));
  p = F::pad(p, F::PadFuncOptions({1, 1, 0, 0}).mode(torch::kCircular));
  return conv(p);
}

ResBlockImpl::ResBlockImpl(int64_t ch) {
  conv1 = register_module("conv1", RangeConv(ch, ch));
  conv2 = register_module("conv2", RangeConv(ch, ch));
}

torch::Tensor ResBlockImpl::forward(const torch::Tensor& x) { return conv2(torch::relu(conv1(x))) + x; }

WeightLayerImpl::WeightLayerImpl(int64_t dim, int64_t heads, double dropout) : heads_(heads) {
  norm1 = register_module("norm1", torch::nn::LayerNorm(torch::nn::LayerNormOptions({dim})));
  qkv = register_module("qkv", torch::nn::Linear(torch::nn::LinearOptions(dim, 3 * dim).bias(false)));
  proj = register_module("proj", torch::nn::Linear(dim, dim));
  norm2 = register_module("norm2", torch::nn::LayerNorm(torch::nn::LayerNormOptions({dim})));
  fc1 = register_module("fc1", torch::nn::Linear(dim, dim));
  fc2 = register_module("fc2", torch::nn::Linear(dim, dim));
  drop = register_module("drop", McDropout(dropout));
}

torch::Tensor WeightLayerImpl::forward(torch::Tensor x) {
  const int64_t n = x.size(0), t = x.size(1), d = x.size(2), dh = d / heads_;
  auto qkv_ = qkv(norm1(x)).reshape({n, t, 3, heads_, dh}).permute({2, 0, 3, 1, 4});  // 3 x n x heads x t x dh
  auto attn = torch::softmax(torch::matmul(qkv_[0], qkv_[1].transpose(-2, -1)) * (1.0 / std::sqrt(double(dh))), -1);
  auto o = torch::matmul(attn, qkv_[2]).transpose(1, 2).reshape({n, t, d});
  x = x + drop(proj(o));
  return x + drop(fc2(drop(torch::gelu(fc1(norm2(x))))));
}

QueryNeighbours query_neighbours(const torch::Tensor& rows, const torch::Tensor& cols, Size2 low) {
  const int64_t h = low[0], w = low[1];
  const double eps = 1e-6;  // a query on a cell centre takes that cell and the next
  auto jf = torch::floor(rows + eps).to(torch::kLong);
  auto kf = torch::floor(cols + eps).to(torch::kLong);
  auto j0 = jf.clamp(0, h - 1), j1 = (jf + 1).clamp(0, h - 1);
  auto k0 = torch::remainder(kf, w), k1 = torch::remainder(kf + 1, w);
  QueryNeighbours q;
  q.index = torch::stack({j0 * w + k0, j0 * w + k1, j1 * w + k0, j1 * w + k1}, 1);
  auto dr0 = (rows - j0.to(rows.dtype())) * 2, dr1 = (rows - j1.to(rows.dtype())) * 2;
  auto dc0 = (cols - kf.to(cols.dtype())) * 2, dc1 = dc0 - 2;
  q.offset = torch::stack({torch::stack({dr0, dc0}, 1), torch::stack({dr0, dc1}, 1), torch::stack({dr1, dc0}, 1),
                           torch::stack({dr1, dc1}, 1)},
                          1);
  return q;
}

std::pair<torch::Tensor, torch::Tensor> output_positions(Size2 low, Size2 out) {
  const int64_t H = out[0], W = out[1];
  auto r = torch::arange(H, torch::kFloat32) * (double(low[0]) / double(H));
  auto c = (torch::arange(W, torch::kFloat32) + 0.5) * (double(low[1]) / double(W)) - 0.5;
  return {r.repeat_interleave(W), c.repeat({H})};
}

IlnNetImpl::IlnNetImpl(const IlnConfig& cfg) : cfg_(cfg) {
  cfg_.validate();
  const int64_t d = cfg_.features;
  head_conv = register_module("head_conv", RangeConv(1, d));
  body = register_module("body", torch::nn::ModuleList());
  for (int64_t i = 0; i < cfg_.resblocks; ++i) body->push_back(ResBlock(d));
  body_conv = register_module("body_conv", RangeConv(d, d));
  pos_embedding = register_module(
      "pos_embedding", torch::nn::Sequential(torch::nn::Linear(2, 64), torch::nn::ReLU(), torch::nn::Linear(64, d),
                                             torch::nn::ReLU(), torch::nn::Linear(d, d)));
  layers = register_module("layers", torch::nn::ModuleList());
  for (int64_t i = 0; i < cfg_.depth; ++i) layers->push_back(WeightLayer(d, cfg_.heads, cfg_.dropout));
  head_norm = register_module("head_norm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({d})));
  weight_head = register_module("weight_head", torch::nn::Linear(d, 1));
}

torch::Tensor IlnNetImpl::encode(const torch::Tensor& x) {
  // The authors feed [-1, 1]; the weights then interpolate the [0, 1] input.
  auto f = head_conv(x * 2 - 1);
  auto r = f;
  for (auto& m : *body) r = m->as<ResBlock>()->forward(r);
  return body_conv(r) + f;
}

torch::Tensor IlnNetImpl::interpolate(const torch::Tensor& feat, const torch::Tensor& x, const QueryNeighbours& q) {
  const int64_t B = feat.size(0), D = feat.size(1), Q = q.index.size(0);
  auto idx = q.index.reshape({-1}).to(feat.device());
  auto z = feat.flatten(2).index_select(2, idx).reshape({B, D, Q, 4}).permute({0, 2, 3, 1});  // B x Q x 4 x D
  auto r = x.flatten(1).index_select(1, idx).reshape({B * Q, 4});
  z = (z + pos_embedding->forward(q.offset.to(feat.device(), feat.scalar_type()))).reshape({B * Q, 4, D});
  for (auto& m : *layers) z = m->as<WeightLayer>()->forward(z);
  auto w = torch::softmax(weight_head(head_norm(z)).squeeze(-1), 1);
  return (w * r).sum(1).reshape({B, Q});
}

torch::Tensor IlnNetImpl::query(const torch::Tensor& x, const torch::Tensor& rows, const torch::Tensor& cols) {
  if (x.dim() != 4 || x.size(1) != 1 || x.size(2) != cfg_.img_size[0] || x.size(3) != cfg_.img_size[1])
    throw UsageError("network input must be B x 1 x " + size_text(cfg_.img_size) + ", got " + dims_text(x));
  const auto feat = encode(x);
  std::vector<torch::Tensor> parts;
  const int64_t chunk = std::max<int64_t>(1, kQueryChunk / x.size(0));
  for (int64_t s = 0; s < rows.size(0); s += chunk) {
    const int64_t n = std::min(chunk, rows.size(0) - s);
    parts.push_back(interpolate(feat, x, query_neighbours(rows.narrow(0, s, n), cols.narrow(0, s, n), cfg_.img_size)));
  }
  return torch::cat(parts, 1);
}

torch::Tensor IlnNetImpl::forward(torch::Tensor x) {
  const auto [rows, cols] = output_positions(cfg_.img_size, cfg_.target_img_size);
  return query(x, rows, cols).reshape({x.size(0), 1, cfg_.target_img_size[0], cfg_.target_img_size[1]});
}

torch::Tensor IlnNetImpl::training_loss(const torch::Tensor& x, const torch::Tensor& y) {
  const int64_t H = y.size(2), W = y.size(3), Q = std::min(cfg_.train_queries, H * W);
  const auto [rows, cols] = output_positions(cfg_.img_size, {H, W});
  torch::Tensor sum = torch::zeros({}, x.options());
  for (int64_t b = 0; b < x.size(0); ++b) {
    auto pick = torch::randperm(H * W, torch::kLong).narrow(0, 0, Q);
    auto pred = query(x.narrow(0, b, 1), rows.index_select(0, pick), cols.index_select(0, pick));
    auto target = y[b].flatten().index_select(0, pick.to(y.device()));
    sum = sum + mean_abs_error(pred.squeeze(0), target);
  }
  return sum / double(x.size(0));
}

void IlnNetImpl::set_mc_dropout(bool on) {
  mc_ = on;
  for (auto& m : modules(/*include_self=*/false))
    if (auto d = std::dynamic_pointer_cast<McDropoutImpl>(m)) d->set_mc(on);
}

void IlnNetImpl::set_output_size(Size2 out) {
  if (out[0] < 1 || out[1] < 1) throw UsageError("ILN output size must be positive, got " + size_text(out));
  cfg_.target_img_size = out;
}

}  // namespace tulip
