#include "model/blocks.h"

#include "model/small_matmul.h"
#include "model/window_geometry.h"

namespace tulip {

torch::Tensor McDropoutImpl::forward(const torch::Tensor& x) {
  if (!active()) return x;
  return torch::dropout(x, p_, /*train=*/true);
}

torch::Tensor DropPathImpl::forward(const torch::Tensor& x) {
  if (p_ <= 0 || !(is_training() || mc_)) return x;
  double keep = 1.0 - p_;
  std::vector<int64_t> shape(x.dim(), 1);
  shape[0] = x.size(0);
  auto mask = torch::empty(shape, x.options()).bernoulli_(keep);
  return x * mask / keep;
}

MlpImpl::MlpImpl(int64_t dim, int64_t hidden, double p) {
  fc1 = register_module("fc1", Linear(dim, hidden));
  fc2 = register_module("fc2", Linear(hidden, dim));
  drop = register_module("drop", McDropout(p));
}

torch::Tensor MlpImpl::forward(torch::Tensor x) {
  x = drop(torch::gelu(fc1(x)));
  return drop(fc2(x));
}

torch::Tensor relative_position_index(Size2 window) {
  int64_t mh = window[0], mw = window[1], n = mh * mw;
  auto index = torch::empty({n, n}, torch::kLong);
  auto a = index.accessor<int64_t, 2>();
  for (int64_t i = 0; i < n; ++i)
    for (int64_t j = 0; j < n; ++j) {
      int64_t drow = i / mw - j / mw, dcol = i % mw - j % mw;
      a[i][j] = (drow + mh - 1) * (2 * mw - 1) + (dcol + mw - 1);
    }
  return index;
}

namespace {

torch::Tensor partition(const torch::Tensor& x, Size2 w) {
  int64_t b = x.size(0), h = x.size(1), wd = x.size(2), c = x.size(3);
  return x.view({b, h / w[0], w[0], wd / w[1], w[1], c}).permute({0, 1, 3, 2, 4, 5}).reshape({-1, w[0] * w[1], c});
}

torch::Tensor unpartition(const torch::Tensor& windows, Size2 w, int64_t b, int64_t h, int64_t wd) {
  int64_t c = windows.size(-1);
  return windows.view({b, h / w[0], wd / w[1], w[0], w[1], c}).permute({0, 1, 3, 2, 4, 5}).reshape({b, h, wd, c});
}

}  // namespace

torch::Tensor shifted_window_mask(Size2 grid, Size2 window, Size2 shift) {
  auto img = torch::empty({1, grid[0], grid[1], 1});
  auto a = img.accessor<float, 4>();
  for (int64_t i = 0; i < grid[0]; ++i)
    for (int64_t j = 0; j < grid[1]; ++j)
      a[0][i][j][0] = static_cast<float>(swin_region(i, grid[0], window[0], shift[0]) * 3 +
                                         swin_region(j, grid[1], window[1], shift[1]));
  auto w = partition(img, window).squeeze(-1);  // nW x N
  auto diff = w.unsqueeze(1) - w.unsqueeze(2);
  return torch::zeros_like(diff).masked_fill(diff != 0, -100.0);
}

WindowAttentionImpl::WindowAttentionImpl(int64_t dim, Size2 window, int64_t heads, bool qkv_bias, double attn_drop_p,
                                         double proj_drop_p)
    : heads_(heads), scale_(std::pow(static_cast<double>(dim / heads), -0.5)) {
  int64_t entries = (2 * window[0] - 1) * (2 * window[1] - 1);
  relative_position_bias_table = register_parameter("relative_position_bias_table", torch::zeros({entries, heads}));
  relative_position_index = register_buffer("relative_position_index", tulip::relative_position_index(window));
  qkv = register_module("qkv", Linear(torch::nn::LinearOptions(dim, 3 * dim).bias(qkv_bias)));
  attn_drop = register_module("attn_drop", McDropout(attn_drop_p));
  proj = register_module("proj", Linear(dim, dim));
  proj_drop = register_module("proj_drop", McDropout(proj_drop_p));
}

torch::Tensor WindowAttentionImpl::forward(const torch::Tensor& x, const torch::Tensor& mask) {
  int64_t bw = x.size(0), n = x.size(1), c = x.size(2);
  auto qkv_out = qkv(x).reshape({bw, n, 3, heads_, c / heads_}).permute({2, 0, 3, 1, 4});
  auto q = qkv_out[0] * scale_, k = qkv_out[1], v = qkv_out[2];
  auto attn = small_matmul(q, k.transpose(-2, -1));  // bw x heads x N x N
  // Module::to(dtype) converts every buffer, the index included.
  auto index = relative_position_index.to(torch::kLong).view(-1);
  auto bias = relative_position_bias_table.index_select(0, index).view({n, n, -1}).permute({2, 0, 1});
  attn = attn + bias.unsqueeze(0).to(attn.dtype());
  if (mask.defined()) {
    int64_t nw = mask.size(0);
    attn = attn.view({bw / nw, nw, heads_, n, n}) + mask.unsqueeze(1).unsqueeze(0).to(attn.dtype());
    attn = attn.view({bw, heads_, n, n});
  }
  attn = attn_drop(torch::softmax(attn, -1));
  auto out = small_matmul(attn, v).transpose(1, 2).reshape({bw, n, c});
  return proj_drop(proj(out));
}

SwinBlockImpl::SwinBlockImpl(const BlockOptions& o) : o_(o) {
  auto ln = [&](int64_t d) { return torch::nn::LayerNorm(torch::nn::LayerNormOptions({d}).eps(o.eps)); };
  norm1 = register_module("norm1", ln(o.dim));
  attn = register_module("attn", WindowAttention(o.dim, o.window, o.heads, o.qkv_bias, o.attn_drop, o.drop));
  drop_path = register_module("drop_path", DropPath(o.drop_path));
  norm2 = register_module("norm2", ln(o.dim));
  mlp = register_module("mlp", Mlp(o.dim, o.mlp_hidden, o.drop));
  if (o.shift[0] > 0 || o.shift[1] > 0)
    attn_mask_ = register_buffer("attn_mask", shifted_window_mask(o.resolution, o.run_window, o.shift));
}

torch::Tensor SwinBlockImpl::forward(torch::Tensor x) {
  int64_t b = x.size(0), h = x.size(1), w = x.size(2);
  TORCH_CHECK(h == o_.resolution[0] && w == o_.resolution[1], "Swin block built for a ", o_.resolution[0], "x",
              o_.resolution[1], " token grid got ", h, "x", w);
  bool shifted = o_.shift[0] > 0 || o_.shift[1] > 0;
  auto y = norm1(x);
  if (shifted) y = torch::roll(y, {-o_.shift[0], -o_.shift[1]}, {1, 2});
  y = unpartition(attn(partition(y, o_.run_window), attn_mask_), o_.run_window, b, h, w);
  if (shifted) y = torch::roll(y, {o_.shift[0], o_.shift[1]}, {1, 2});
  x = x + drop_path(y);
  return x + drop_path(mlp(norm2(x)));
}

torch::nn::ModuleList make_blocks(const ModelConfig& cfg, int64_t stage, const std::vector<double>& drop_path) {
  torch::nn::ModuleList blocks;
  for (int64_t k = 0; k < cfg.depths[stage]; ++k) {
    BlockOptions o;
    o.dim = cfg.stage_dim(stage);
    o.heads = cfg.num_heads[stage];
    o.resolution = cfg.stage_resolution(stage);
    o.window = cfg.window_size;
    o.run_window = cfg.stage_window(stage);
    o.shift = k % 2 == 1 ? cfg.stage_shift(stage) : Size2{0, 0};
    o.mlp_hidden = cfg.mlp_hidden(o.dim);
    o.qkv_bias = cfg.qkv_bias;
    o.drop = cfg.drop_rate;
    o.attn_drop = cfg.attn_drop_rate;
    o.drop_path = drop_path.at(k);
    o.eps = cfg.layer_norm_eps;
    blocks->push_back(SwinBlock(o));
  }
  return blocks;
}

}  // namespace tulip
