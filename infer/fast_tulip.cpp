#include "infer/fast_tulip.h"

#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <chrono>
#include <map>
#include <string>
#include <vector>

#include "infer/engine_ops.h"
#include "infer/kernels/activation.h"
#include "infer/kernels/attention.h"
#include "infer/kernels/gemm.h"
#include "infer/kernels/norm.h"
#include "util/error.h"
#include "model/window_geometry.h"

namespace tulip {

namespace {

using kernels::AttnArgs;
using kernels::run_attention;
using torch::Tensor;
using Index = std::vector<int64_t>;

// ---------------------------------------------------------------- kernels

// out[b*n_out + r] = in[b*n_in + g[r]] for rows of `c` floats.
Tensor gather_rows(const Tensor& in, const Index& g, int64_t n_in) {
  const int64_t c = in.size(1), rows = in.size(0), b = rows / n_in, n_out = static_cast<int64_t>(g.size());
  auto out = torch::empty({b * n_out, c}, in.options());
  const float* src = in.data_ptr<float>();
  float* dst = out.data_ptr<float>();
  const int64_t* gi = g.data();
  at::parallel_for(0, b * n_out, 256, [&](int64_t lo, int64_t hi) {
    for (int64_t r = lo; r < hi; ++r) {
      const int64_t bb = r / n_out, rr = r % n_out;
      std::memcpy(dst + r * c, src + (bb * n_in + gi[rr]) * c, sizeof(float) * c);
    }
  });
  return out;
}

Index inverse(const Index& perm) {
  Index pos(perm.size());
  for (size_t r = 0; r < perm.size(); ++r) pos[static_cast<size_t>(perm[r])] = static_cast<int64_t>(r);
  return pos;
}

// Rows of `want` (token ids) located in an order whose inverse is `pos`.
Index compose(const Index& want, const Index& pos) {
  Index g(want.size());
  for (size_t r = 0; r < want.size(); ++r) g[r] = pos[static_cast<size_t>(want[r])];
  return g;
}

// ---------------------------------------------------------------- plan

struct FLevel {
  int64_t h = 0, w = 0, l = 0, n = 0, nw = 0;
  Size2 window{1, 1}, shift{0, 0};
  Index perm[2], pos[2];  // window order without / with the cyclic shift
  Tensor mask;            // nW x N x N (shifted blocks), float
};

struct FBlock {
  int64_t dim = 0, heads = 0, hidden = 0;
  bool shifted = false;
  double drop_path = 0;
  Tensor ln1_w, ln1_b, qkv_b, bias, proj_b, ln2_w, ln2_b, fc1_b, fc2_b;
  GemmWeight qkv_wt, proj_wt, fc1_wt, fc2_wt;
};

struct FStage {
  int level = 0;
  std::vector<FBlock> blocks;
  int end_order = 0;  // order of the tokens after the last block
  // Encoder: patch merging to level+1 (gather into merge order, LN, reduction).
  Index merge_gather;
  Tensor merge_ln_w, merge_ln_b;
  GemmWeight merge_wt;
  // Decoder: skip linear split in two (x part, skip part).
  GemmWeight skip_wt_x, skip_wt_s;
  Tensor skip_b;
  // Up-sampling to level-1 (decoder, or first_patch_expanding for the bottleneck).
  bool has_up = false;
  GemmWeight up_wt;
  Tensor up_b, up_ln_w, up_ln_b;  // up_b (unmerging) or up_ln (expanding)
  Index up_gather;                        // expanded rows -> P0 of level-1
};

// The network's weights as views: matrix() for a GEMM weight, which
// gemm_weight copies anyway; at() an own copy, for what the engine keeps.
struct Weights {
  std::map<std::string, Tensor> t;
  const Tensor& matrix(const std::string& k) const {
    auto it = t.find(k);
    if (it == t.end()) throw DataError("fast inference: the network has no weight '" + k + "'");
    return it->second;
  }
  Tensor at(const std::string& k) const { return matrix(k).clone(); }
  bool has(const std::string& k) const { return t.count(k) > 0; }
};


}  // namespace

struct FastTulip::Impl {
  ModelConfig cfg;
  bool ok = false;
  Precision precision = Precision::fp32;  // resolved: fp32 or bf16
  std::vector<FLevel> levels;
  std::vector<FStage> enc, dec;
  // Patch embedding.
  Index embed_index;  // (L0 * K) offsets into in_chans x H x W, rows in P0 of level 0
  int64_t embed_k = 0;
  GemmWeight embed_wt;
  Tensor embed_b, embed_ln_w, embed_ln_b;
  // Head.
  int64_t head_r = 1;
  GemmWeight head_wt;
  Tensor norm_up_w, norm_up_b, head_b, head_ln_w, head_ln_b, pred_w;
  Index out_pixel;  // (L0 * R) output pixel of each head row
  double flops = 0;
  // Seconds per phase of forward() when profiling (summed over calls).
  bool profiling = false;
  std::vector<std::pair<std::string, double>> phases;
  // Measured on the 2-core machine (tulip bench infer --profile): chunks of
  // up to 512 rows; blocks of under 200 rows a thread (tulip_base's two
  // deepest stages at batch 1) run unchunked.
  int64_t chunk_rows = 512;
  int64_t whole_rows = 200;

  void build(TulipNetImpl& net);
  GemmWeight weight(const Tensor& w, bool keep_fp32 = false) const;
  // The plan, piece by piece (build's steps, in order).
  bool cpu_weights(TulipNetImpl& net, Weights& sd) const;
  void build_levels();
  std::vector<std::vector<double>> drop_path_rates() const;
  void add_gemm(int64_t m, int64_t k, int64_t n) { flops += 2.0 * double(m) * double(k) * double(n); }
  FBlock build_block(const Weights& sd, const std::string& prefix, int64_t level, int64_t k, double drop_path);
  FStage build_stage(const Weights& sd, const std::string& prefix, int64_t level, const std::vector<double>& rates);
  void build_merge(const Weights& sd, FStage& st, int64_t level);
  void build_up(const Weights& sd, FStage& st, const std::string& prefix, int64_t level);
  void build_embedding(const Weights& sd);
  void build_encoder(const Weights& sd, const std::vector<std::vector<double>>& rates);
  void build_decoder(const Weights& sd, const std::vector<std::vector<double>>& rates);
  void build_head(const Weights& sd);
  void mark(const std::string& phase, std::chrono::steady_clock::time_point& t0);
  Tensor forward(const Tensor& x, bool mc);
  // forward's steps.
  Tensor embed(const Tensor& input, bool mc) const;
  void run_stage(Tensor& x, const FStage& st, int64_t batch, bool mc);
  // merge and head take their input by value and drop it once used, so it
  // is not held beside their outputs.
  Tensor merge(Tensor x, const FStage& st) const;
  Tensor up(const Tensor& x, const FStage& st) const;
  Tensor skip(const Tensor& x, const Tensor& from_encoder, const FStage& st) const;
  Tensor head(Tensor x, int64_t batch) const;
  void run_block(Tensor& x, const FBlock& b, const FLevel& lv, int64_t batch, bool mc);
  struct BlockRows;
  // A block's MC draws (undefined when inactive): attention dropout, DropPath per row.
  struct McDraws {
    Tensor drop, keep1, keep2;
  };
  void run_block_bf16(Tensor& x, const FBlock& b, const FLevel& lv, const McDraws& d, int64_t per) const;
  void block_bf16(const BlockRows& r, const FBlock& b, const FLevel& lv) const;
};


// torch's N x K weight as the engine's K x N, with a bf16 copy in bf16 mode.
// The patch embedding and the head stay fp32: the embedding's input is the
// range image itself, whose precision bf16's 8-bit mantissa would cut, and
// the head writes the ranges (in bf16 it cost 0.003 IoU more on simulated
// KITTI scans with the shipped model); together they are ~8% of the GEMM work.
GemmWeight FastTulip::Impl::weight(const Tensor& w, bool keep_fp32) const {
  return gemm_weight(w, precision == Precision::bf16 && !keep_fp32);
}

// The weights as CPU fp32 views; false when the network is elsewhere or
// in another type, which the fast path does not run.
bool FastTulip::Impl::cpu_weights(TulipNetImpl& net, Weights& sd) const {
  for (auto& [name, v] : net.state_dict()) {
    const bool index = name.find("relative_position_index") != std::string::npos;
    if (!v.device().is_cpu() || (v.scalar_type() != torch::kFloat && !index)) return false;
    sd.t[name] = v.detach().contiguous();
  }
  return true;
}

// Token grids, window orders (without and with the cyclic shift) and masks.
void FastTulip::Impl::build_levels() {
  levels.assign(size_t(cfg.num_stages()), FLevel{});
  for (int64_t i = 0; i < cfg.num_stages(); ++i) {
    FLevel& lv = levels[i];
    const Size2 r = cfg.stage_resolution(i);
    lv.h = r[0];
    lv.w = r[1];
    lv.l = lv.h * lv.w;
    lv.window = cfg.stage_window(i);
    lv.shift = cfg.stage_shift(i);
    lv.n = lv.window[0] * lv.window[1];
    lv.nw = lv.l / lv.n;
    const int64_t mh = lv.window[0], mw = lv.window[1], wpr = lv.w / mw;
    auto y_of = [&](int64_t win, int64_t t) { return (win / wpr) * mh + t / mw; };
    auto x_of = [&](int64_t win, int64_t t) { return (win % wpr) * mw + t % mw; };
    for (int s = 0; s < 2; ++s) {
      const int64_t sh = s ? lv.shift[0] : 0, sw = s ? lv.shift[1] : 0;
      Index& p = lv.perm[s];
      p.resize(lv.l);
      for (int64_t win = 0; win < lv.nw; ++win)
        for (int64_t t = 0; t < lv.n; ++t)
          p[win * lv.n + t] = ((y_of(win, t) + sh) % lv.h) * lv.w + (x_of(win, t) + sw) % lv.w;
      lv.pos[s] = inverse(p);
    }
    if (lv.shift[0] == 0 && lv.shift[1] == 0) continue;
    lv.mask = torch::zeros({lv.nw, lv.n, lv.n});
    float* m = lv.mask.data_ptr<float>();
    std::vector<int64_t> reg(lv.n);
    for (int64_t win = 0; win < lv.nw; ++win) {
      for (int64_t t = 0; t < lv.n; ++t)
        reg[t] = swin_region(y_of(win, t), lv.h, mh, lv.shift[0]) * 3 + swin_region(x_of(win, t), lv.w, mw, lv.shift[1]);
      for (int64_t a = 0; a < lv.n; ++a)
        for (int64_t b = 0; b < lv.n; ++b) m[(win * lv.n + a) * lv.n + b] = reg[a] == reg[b] ? 0.f : -100.f;
    }
  }
}

// Drop path rates: linspace(0, rate, sum of depths), sliced per stage.
std::vector<std::vector<double>> FastTulip::Impl::drop_path_rates() const {
  int64_t total = 0;
  for (auto d : cfg.depths) total += d;
  std::vector<std::vector<double>> rates;
  int64_t i = 0;
  for (auto d : cfg.depths) {
    rates.emplace_back();
    for (int64_t k = 0; k < d; ++k, ++i)
      rates.back().push_back(total == 1 ? 0.0 : cfg.drop_path_rate * double(i) / double(total - 1));
  }
  return rates;
}

// Block k of a stage at `level`; q's rows of the qkv weight carry the
// attention scale, the relative position bias is gathered once.
FBlock FastTulip::Impl::build_block(const Weights& sd, const std::string& prefix, int64_t level, int64_t k,
                                    double drop_path) {
  const FLevel& lv = levels[level];
  const int64_t dim = cfg.stage_dim(level), heads = cfg.num_heads[level];
  const float scale = static_cast<float>(std::pow(double(dim / heads), -0.5));
  const std::string p = prefix + "blocks." + std::to_string(k) + ".";
  FBlock b;
  b.dim = dim;
  b.heads = heads;
  b.hidden = cfg.mlp_hidden(dim);
  b.shifted = k % 2 == 1 && (lv.shift[0] > 0 || lv.shift[1] > 0);
  b.drop_path = drop_path;
  b.ln1_w = sd.at(p + "norm1.weight");
  b.ln1_b = sd.at(p + "norm1.bias");
  Tensor wq = sd.at(p + "attn.qkv.weight");  // 3C x C
  wq.slice(0, 0, dim).mul_(scale);
  b.qkv_wt = weight(wq);
  if (sd.has(p + "attn.qkv.bias")) {
    b.qkv_b = sd.at(p + "attn.qkv.bias");
    b.qkv_b.slice(0, 0, dim).mul_(scale);
  }
  const auto table = sd.at(p + "attn.relative_position_bias_table");  // E x heads
  const auto index = sd.at(p + "attn.relative_position_index").to(torch::kLong).view(-1);
  if (index.size(0) != lv.n * lv.n)
    throw DataError("fast inference: " + p + "attn.relative_position_index does not match the window");
  b.bias = table.index_select(0, index).view({lv.n, lv.n, heads}).permute({2, 0, 1}).contiguous();
  b.proj_wt = weight(sd.matrix(p + "attn.proj.weight"));
  b.proj_b = sd.at(p + "attn.proj.bias");
  b.ln2_w = sd.at(p + "norm2.weight");
  b.ln2_b = sd.at(p + "norm2.bias");
  b.fc1_wt = weight(sd.matrix(p + "mlp.fc1.weight"));
  b.fc1_b = sd.at(p + "mlp.fc1.bias");
  b.fc2_wt = weight(sd.matrix(p + "mlp.fc2.weight"));
  b.fc2_b = sd.at(p + "mlp.fc2.bias");
  add_gemm(lv.l, dim, 3 * dim);
  add_gemm(lv.l, dim, dim);
  add_gemm(lv.l, dim, b.hidden);
  add_gemm(lv.l, b.hidden, dim);
  flops += 4.0 * double(lv.l) * double(lv.n) * double(dim);  // q k^T and a v
  return b;
}

FStage FastTulip::Impl::build_stage(const Weights& sd, const std::string& prefix, int64_t level,
                                    const std::vector<double>& rates) {
  FStage st;
  st.level = static_cast<int>(level);
  for (int64_t k = 0; k < cfg.depths[level]; ++k) st.blocks.push_back(build_block(sd, prefix, level, k, rates[k]));
  st.end_order = !st.blocks.empty() && st.blocks.back().shifted ? 1 : 0;
  return st;
}

// Patch merging of an encoder stage into level+1: gather into merge order, LN, reduction.
void FastTulip::Impl::build_merge(const Weights& sd, FStage& st, int64_t level) {
  const FLevel& lv = levels[level];
  const FLevel& nx = levels[level + 1];
  const int64_t d = cfg.stage_dim(level);
  const std::string p = "layers." + std::to_string(level) + ".downsample.";
  st.merge_ln_w = sd.at(p + "norm.weight");
  st.merge_ln_b = sd.at(p + "norm.bias");
  st.merge_wt = weight(sd.matrix(p + "reduction.weight"));
  add_gemm(nx.l, 4 * d, 2 * d);
  st.merge_gather.resize(nx.l * 4);
  const Index& cur = lv.pos[st.end_order];
  for (int64_t r = 0; r < nx.l; ++r) {
    const int64_t id = nx.perm[0][r], y = id / nx.w, x = id % nx.w;
    for (int64_t q = 0; q < 4; ++q) {
      const int64_t rp = q % 2, cp = q / 2;
      st.merge_gather[r * 4 + q] = cur[(2 * y + rp) * lv.w + 2 * x + cp];
    }
  }
}

// Up-sampling (patch unmerging or expanding) of `prefix` at `level` into level-1.
void FastTulip::Impl::build_up(const Weights& sd, FStage& st, const std::string& prefix, int64_t level) {
  const FLevel& lv = levels[level];
  const FLevel& lo = levels[level - 1];
  const int64_t d = cfg.stage_dim(level), half = d / 2;
  st.has_up = true;
  if (cfg.patch_unmerging) {
    // conv out channel c*4 + i*2 + j -> column (i*2 + j)*half + c
    auto w = sd.matrix(prefix + "expand.weight").view({half, 4, d}).transpose(0, 1).reshape({2 * d, d});
    st.up_wt = weight(w);
    st.up_b = sd.at(prefix + "expand.bias").view({half, 4}).t().reshape({2 * d}).contiguous();
  } else {
    st.up_wt = weight(sd.matrix(prefix + "expand.weight"));  // columns already (i j c)
    st.up_ln_w = sd.at(prefix + "norm.weight");
    st.up_ln_b = sd.at(prefix + "norm.bias");
  }
  add_gemm(lv.l, d, 2 * d);
  const Index& cur = lv.pos[st.end_order];
  const Index& want = lo.perm[0];
  st.up_gather.resize(lo.l);
  for (int64_t r = 0; r < lo.l; ++r) {
    const int64_t id = want[r], y = id / lo.w, x = id % lo.w;
    const int64_t parent = (y / 2) * lv.w + x / 2, sub = (y % 2) * 2 + x % 2;
    st.up_gather[r] = cur[parent] * 4 + sub;
  }
}

// Patch embedding as im2col + GEMM, rows in P0 of level 0.
void FastTulip::Impl::build_embedding(const Weights& sd) {
  const auto [ph, pw] = cfg.patch_size;
  const int64_t pad = cfg.circular_padding ? pw / 2 : 0, kw = cfg.circular_padding ? 2 * pw : pw;
  const int64_t H = cfg.img_size[0], W = cfg.img_size[1], cin = cfg.in_chans;
  embed_k = cin * ph * kw;
  const FLevel& l0 = levels[0];
  embed_index.resize(l0.l * embed_k);
  for (int64_t r = 0; r < l0.l; ++r) {
    const int64_t id = l0.perm[0][r], ty = id / l0.w, tx = id % l0.w;
    int64_t k = 0;
    for (int64_t ci = 0; ci < cin; ++ci)
      for (int64_t a = 0; a < ph; ++a)
        for (int64_t b = 0; b < kw; ++b, ++k) {
          const int64_t y = ty * ph + a, x = ((tx * pw + b - pad) % W + W) % W;
          embed_index[r * embed_k + k] = (ci * H + y) * W + x;
        }
  }
  embed_wt = weight(sd.matrix("patch_embed.proj.weight").reshape({cfg.embed_dim, embed_k}), /*keep_fp32=*/true);
  embed_b = sd.at("patch_embed.proj.bias");
  embed_ln_w = sd.at("patch_embed.norm.weight");
  embed_ln_b = sd.at("patch_embed.norm.bias");
  add_gemm(l0.l, embed_k, cfg.embed_dim);
}

// Encoder stages, each ending in patch merging but the bottleneck, which expands.
void FastTulip::Impl::build_encoder(const Weights& sd, const std::vector<std::vector<double>>& rates) {
  enc.clear();
  const int64_t stages = cfg.num_stages();
  for (int64_t i = 0; i < stages; ++i) {
    FStage st = build_stage(sd, "layers." + std::to_string(i) + ".", i, rates[i]);
    if (i + 1 < stages) build_merge(sd, st, i);
    else build_up(sd, st, "first_patch_expanding.", i);
    enc.push_back(std::move(st));
  }
}

// Decoder stages from the deepest skip up: the skip linear split in its x and
// skip halves, then up-sampling but at level 0.
void FastTulip::Impl::build_decoder(const Weights& sd, const std::vector<std::vector<double>>& rates) {
  dec.clear();
  const int64_t stages = cfg.num_stages();
  for (int64_t j = 0; j + 1 < stages; ++j) {
    const int64_t k = stages - 2 - j, d = cfg.stage_dim(k);
    const std::string up = "layers_up." + std::to_string(j) + ".", skip = "skip_connection_layers." + std::to_string(j) + ".";
    FStage st = build_stage(sd, up, k, rates[k]);
    const auto& w = sd.matrix(skip + "weight");  // d x 2d
    st.skip_wt_x = weight(w.slice(1, 0, d));
    st.skip_wt_s = weight(w.slice(1, d, 2 * d));
    st.skip_b = sd.at(skip + "bias");
    add_gemm(levels[k].l, 2 * d, d);
    if (k > 0) build_up(sd, st, up + "upsample.", k);
    dec.push_back(std::move(st));
  }
}

// The head: final norm, pixel shuffle (or patch expanding) and the 1x1
// prediction, with the output pixel of every expanded row.
void FastTulip::Impl::build_head(const Weights& sd) {
  const Size2 r = cfg.head_factors();
  const int64_t c = cfg.embed_dim, rr = r[0] * r[1];
  head_r = rr;
  norm_up_w = sd.at("norm_up.weight");
  norm_up_b = sd.at("norm_up.bias");
  pred_w = sd.at("decoder_pred.weight").reshape({c}).contiguous();
  if (cfg.pixel_shuffle) {
    // conv channel c*rr + s -> column s*C + c
    auto w = sd.matrix("ps_head.conv_expand.0.weight").view({c, rr, c}).transpose(0, 1).reshape({rr * c, c});
    head_wt = weight(w, /*keep_fp32=*/true);
    head_b = sd.at("ps_head.conv_expand.0.bias").view({c, rr}).t().reshape({rr * c}).contiguous();
  } else {
    head_wt = weight(sd.matrix("final_patch_expanding.expand.weight"), /*keep_fp32=*/true);
    head_ln_w = sd.at("final_patch_expanding.norm.weight");
    head_ln_b = sd.at("final_patch_expanding.norm.bias");
  }
  const FLevel& l0 = levels[0];
  add_gemm(l0.l, c, rr * c);
  add_gemm(l0.l * rr, c, 1);
  const Index& cur = l0.perm[dec.back().end_order];
  out_pixel.resize(l0.l * rr);
  const int64_t wt = cfg.target_img_size[1];
  for (int64_t row = 0; row < l0.l; ++row) {
    const int64_t id = cur[row], y = id / l0.w, x = id % l0.w;
    for (int64_t s = 0; s < rr; ++s) out_pixel[row * rr + s] = (y * r[0] + s / r[1]) * wt + x * r[1] + s % r[1];
  }
}

void FastTulip::Impl::build(TulipNetImpl& net) {
  cfg = net.config();
  Weights sd;
  ok = cpu_weights(net, sd);
  if (!ok) return;
  torch::NoGradGuard no_grad;
  flops = 0;
  build_levels();
  const auto rates = drop_path_rates();
  build_embedding(sd);
  build_encoder(sd, rates);
  build_decoder(sd, rates);
  build_head(sd);
}

namespace {

// Dropout that samples only in MC mode.
Tensor mc_drop(const Tensor& x, double p, bool mc) {
  if (!mc || p <= 0) return x;
  return torch::dropout(x, p, /*train=*/true);
}

// Per-row scale of DropPath: rows of sample b get keep_b / (1 - p); undefined when inactive.
Tensor drop_path_rows(double p, bool mc, int64_t batch, int64_t rows_per_sample) {
  if (!mc || p <= 0) return {};
  auto keep = torch::empty({batch, 1}).bernoulli_(1.0 - p).div_(1.0 - p);
  return keep.expand({batch, rows_per_sample}).reshape({batch * rows_per_sample, 1});
}

void add_residual(Tensor& x, const Tensor& y, const Tensor& scale) {
  if (scale.defined())
    x.addcmul_(y, scale);
  else
    x.add_(y);
}

}  // namespace

// The rows of whole windows one bf16 block pass works on, with the MC draws
// that fall on them (null when inactive).
struct FastTulip::Impl::BlockRows {
  float* x;            // rows x C, updated in place
  int64_t rows, w0;    // w0: global index of the first window
  const float* drop;   // attention dropout keep mask of these windows
  const float* keep1;  // DropPath scale per row, attention branch
  const float* keep2;  // DropPath scale per row, MLP branch
};

namespace {

// x[r] += keep[r] * y[r] for rows of c values.
void add_kept_rows(float* x, const float* y, const float* keep, int64_t rows, int64_t c) {
  for (int64_t r = 0; r < rows; ++r) {
    const float k = keep[r];
    if (k == 0.f) continue;
    for (int64_t j = 0; j < c; ++j) x[r * c + j] += k * y[r * c + j];
  }
}

// The bf16 product of a residual branch added into x: in the product's own
// pass, or through `tmp` when DropPath scales the branch per row.
void add_branch(const GemmWeight& w, const Tensor& bias, const uint16_t* in, float* x, const float* keep,
                int64_t rows, float* tmp) {
  kernels::Bf16Epilogue e;
  e.bias = bias.defined() ? bias.data_ptr<float>() : nullptr;
  if (!keep) {
    e.accumulate = true;
    w.bf16->multiply(rows, in, x, e);
    return;
  }
  w.bf16->multiply(rows, in, tmp, e);
  add_kept_rows(x, tmp, keep, rows, w.cols());
}

template <class T>
T* sized(std::vector<T>& v, int64_t n) {
  v.resize(static_cast<size_t>(n));
  return v.data();
}

}  // namespace

// One Swin block in bf16: LayerNorms write bf16 rows, each product applies
// its bias, GELU or residual add itself; attention runs in fp32. Inner loops
// run threaded unless the caller is already one of the threads.
void FastTulip::Impl::block_bf16(const BlockRows& r, const FBlock& b, const FLevel& lv) const {
  const int64_t c = b.dim, n = lv.n, windows = r.rows / n;
  const float eps = static_cast<float>(cfg.layer_norm_eps);
  thread_local std::vector<uint16_t> in16, hidden16;
  thread_local std::vector<float> qkv, att;
  uint16_t* a16 = sized(in16, r.rows * c);
  float* q = sized(qkv, r.rows * 3 * c);
  float* o = sized(att, r.rows * c);
  auto norm = [&](const Tensor& w, const Tensor& bias) {
    const kernels::NormArgs na{r.x, c, w.data_ptr<float>(), bias.data_ptr<float>(), eps};
    at::parallel_for(0, r.rows, 64, [&](int64_t lo, int64_t hi) { kernels::layer_norm_rows_bf16(na, lo, hi, a16); });
  };
  norm(b.ln1_w, b.ln1_b);
  kernels::Bf16Epilogue qe;
  qe.bias = b.qkv_b.defined() ? b.qkv_b.data_ptr<float>() : nullptr;
  b.qkv_wt.bf16->multiply(r.rows, a16, q, qe);
  const AttnArgs a{q, b.bias.data_ptr<float>(), b.shifted ? lv.mask.data_ptr<float>() : nullptr, r.drop,
                   static_cast<float>(1.0 / (1.0 - cfg.attn_drop_rate)), o, n, c, b.heads, c / b.heads, lv.nw, r.w0};
  at::parallel_for(0, windows * b.heads, 8, [&](int64_t lo, int64_t hi) { run_attention(a, lo, hi); });
  at::parallel_for(0, r.rows, 64, [&](int64_t lo, int64_t hi) { kernels::to_bf16(o + lo * c, a16 + lo * c, (hi - lo) * c); });
  add_branch(b.proj_wt, b.proj_b, a16, r.x, r.keep1, r.rows, o);
  norm(b.ln2_w, b.ln2_b);
  uint16_t* h16 = sized(hidden16, r.rows * b.hidden);
  kernels::Bf16Epilogue fe;
  fe.bias = b.fc1_b.data_ptr<float>();
  fe.gelu = true;
  b.fc1_wt.bf16->multiply(r.rows, a16, h16, fe);
  add_branch(b.fc2_wt, b.fc2_b, h16, r.x, r.keep2, r.rows, o);
}

// The bf16 block over x in passes of `per` windows, threaded across passes
// (one pass: threaded inside it).
void FastTulip::Impl::run_block_bf16(Tensor& x, const FBlock& b, const FLevel& lv, const McDraws& d,
                                     int64_t per) const {
  const int64_t n = lv.n, c = b.dim, windows = x.size(0) / n, passes = (windows + per - 1) / per;
  // Raw row pointers: the per-row scales must be materialized (batch 1 is an expanded view).
  const Tensor keep1 = d.keep1.defined() ? d.keep1.contiguous() : d.keep1;
  const Tensor keep2 = d.keep2.defined() ? d.keep2.contiguous() : d.keep2;
  auto rows_of = [&](int64_t w0, int64_t w1) {
    auto ptr = [&](const Tensor& t, int64_t per_window) {
      return t.defined() ? t.data_ptr<float>() + w0 * per_window : nullptr;
    };
    return BlockRows{x.data_ptr<float>() + w0 * n * c, (w1 - w0) * n, w0, ptr(d.drop, b.heads * n * n),
                     ptr(keep1, n), ptr(keep2, n)};
  };
  if (passes == 1) return block_bf16(rows_of(0, windows), b, lv);
  at::parallel_for(0, passes, 1, [&](int64_t lo, int64_t hi) {
    for (int64_t p = lo; p < hi; ++p) block_bf16(rows_of(p * per, std::min(windows, (p + 1) * per)), b, lv);
  });
}

void FastTulip::Impl::run_block(Tensor& x, const FBlock& b, const FLevel& lv, int64_t batch, bool mc) {
  const double eps = cfg.layer_norm_eps;
  const int64_t rows = x.size(0), c = b.dim, n = lv.n, windows = rows / n;
  // Random draws first, in the plain path's order (attention branch, then MLP branch).
  Tensor drop;
  if (mc && cfg.attn_drop_rate > 0) drop = torch::empty({windows * b.heads, n, n}).bernoulli_(1.0 - cfg.attn_drop_rate);
  const bool dropout = mc && cfg.drop_rate > 0;
  const int64_t threads = at::get_num_threads();
  // Few rows (the deep stages): whole-matrix ops with threaded BLAS, so each
  // weight matrix is read once rather than once per small chunk.
  const bool whole = dropout || rows < whole_rows * threads;
  // bf16 without Dropout: the fused block (its DropPath draws are taken up front).
  const bool fused = !dropout && precision == Precision::bf16;
  Tensor s1, s2;
  if (!whole || fused) {
    s1 = drop_path_rows(b.drop_path, mc, batch, rows / batch);
    s2 = drop_path_rows(b.drop_path, mc, batch, rows / batch);
  }
  // Whole windows per chunk, at least two chunks a thread: every op of the
  // block on one chunk stays in cache, single-threaded BLAS per chunk.
  const int64_t per = std::max<int64_t>(1, std::min<int64_t>(std::max<int64_t>(1, chunk_rows / n),
                                                             windows / std::max<int64_t>(1, 2 * threads)));
  const int64_t chunks = (windows + per - 1) / per;
  auto chunk = [&](int64_t w0, int64_t w1, bool draw) {
    auto xc = x.slice(0, w0 * n, w1 * n);
    auto y = torch::layer_norm(xc, {c}, b.ln1_w, b.ln1_b, eps);
    auto qkv = linear(y, b.qkv_wt, b.qkv_b);
    auto att = torch::empty({(w1 - w0) * n, c}, xc.options());
    AttnArgs a{qkv.data_ptr<float>(),
               b.bias.data_ptr<float>(),
               b.shifted ? lv.mask.data_ptr<float>() : nullptr,
               drop.defined() ? drop.data_ptr<float>() + w0 * b.heads * n * n : nullptr,
               static_cast<float>(1.0 / (1.0 - cfg.attn_drop_rate)),
               att.data_ptr<float>(),
               n,
               c,
               b.heads,
               c / b.heads,
               lv.nw,
               w0};
    if (draw) {
      // Unchunked call (Dropout draws, or few rows): parallel over (window, head) units.
      at::parallel_for(0, (w1 - w0) * b.heads, 8, [&](int64_t lo, int64_t hi) { run_attention(a, lo, hi); });
      y = mc_drop(linear(att, b.proj_wt, b.proj_b), cfg.drop_rate, mc);
      add_residual(xc, y, drop_path_rows(b.drop_path, mc, batch, rows / batch));
      y = torch::layer_norm(xc, {c}, b.ln2_w, b.ln2_b, eps);
      y = mc_drop(gelu_(linear(y, b.fc1_wt, b.fc1_b)), cfg.drop_rate, mc);
      y = mc_drop(linear(y, b.fc2_wt, b.fc2_b), cfg.drop_rate, mc);
      add_residual(xc, y, drop_path_rows(b.drop_path, mc, batch, rows / batch));
      return;
    }
    run_attention(a, 0, (w1 - w0) * b.heads);
    add_residual(xc, linear(att, b.proj_wt, b.proj_b), s1.defined() ? s1.slice(0, w0 * n, w1 * n) : s1);
    y = torch::layer_norm(xc, {c}, b.ln2_w, b.ln2_b, eps);
    y = linear(gelu_(linear(y, b.fc1_wt, b.fc1_b)), b.fc2_wt, b.fc2_b);
    add_residual(xc, y, s2.defined() ? s2.slice(0, w0 * n, w1 * n) : s2);
  };
  if (fused) return run_block_bf16(x, b, lv, {drop, s1, s2}, whole ? windows : per);
  if (whole) {
    chunk(0, windows, true);
    return;
  }
  at::parallel_for(0, chunks, 1, [&](int64_t lo, int64_t hi) {
    c10::InferenceMode guard;
    for (int64_t ch = lo; ch < hi; ++ch) chunk(ch * per, std::min(windows, (ch + 1) * per), false);
  });
}

void FastTulip::Impl::mark(const std::string& phase, std::chrono::steady_clock::time_point& t0) {
  if (!profiling) return;
  const auto t1 = std::chrono::steady_clock::now();
  const double s = std::chrono::duration<double>(t1 - t0).count();
  t0 = t1;
  for (auto& [name, v] : phases)
    if (name == phase) {
      v += s;
      return;
    }
  phases.emplace_back(phase, s);
}

// Patch embedding: im2col gather, GEMM, LayerNorm, dropout.
Tensor FastTulip::Impl::embed(const Tensor& input, bool mc) const {
  const int64_t batch = input.size(0);
  const FLevel& l0 = levels[0];
  const auto xin = input.contiguous();
  const int64_t per = xin.numel() / batch;
  auto patches = torch::empty({batch * l0.l, embed_k});
  const float* src = xin.data_ptr<float>();
  float* dst = patches.data_ptr<float>();
  const int64_t m = l0.l * embed_k;
  const int64_t* idx = embed_index.data();
  at::parallel_for(0, batch * m, 4096, [&](int64_t lo, int64_t hi) {
    for (int64_t e = lo; e < hi; ++e) dst[e] = src[(e / m) * per + idx[e % m]];
  });
  const auto x = torch::layer_norm(linear(patches, embed_wt, embed_b), {cfg.embed_dim}, embed_ln_w, embed_ln_b,
                                   cfg.layer_norm_eps);
  return mc_drop(x, cfg.drop_rate, mc);
}

// The stage's blocks, each in its window order (plain or shifted).
void FastTulip::Impl::run_stage(Tensor& x, const FStage& st, int64_t batch, bool mc) {
  const FLevel& lv = levels[st.level];
  int order = 0;
  for (const FBlock& b : st.blocks) {
    const int want = b.shifted ? 1 : 0;
    if (want != order) x = gather_rows(x, compose(lv.perm[want], lv.pos[order]), lv.l);
    order = want;
    run_block(x, b, lv, batch, mc);
  }
}

Tensor FastTulip::Impl::merge(Tensor x, const FStage& st) const {
  const int64_t d = cfg.stage_dim(st.level);
  const Tensor y = gather_rows(x, st.merge_gather, levels[st.level].l).view({-1, 4 * d});
  x = Tensor();
  return linear(torch::layer_norm(y, {4 * d}, st.merge_ln_w, st.merge_ln_b, cfg.layer_norm_eps), st.merge_wt,
                Tensor());
}

Tensor FastTulip::Impl::up(const Tensor& x, const FStage& st) const {
  const int64_t d = cfg.stage_dim(st.level);
  Tensor y = linear(x, st.up_wt, cfg.patch_unmerging ? st.up_b : Tensor()).view({-1, d / 2});
  if (!cfg.patch_unmerging) y = torch::layer_norm(y, {d / 2}, st.up_ln_w, st.up_ln_b, cfg.layer_norm_eps);
  return gather_rows(y, st.up_gather, levels[st.level].l * 4);
}

// The decoder's skip linear on [x, skip] as two GEMMs into one output.
Tensor FastTulip::Impl::skip(const Tensor& x, const Tensor& from_encoder, const FStage& st) const {
  Tensor y = linear(x, st.skip_wt_x, st.skip_b);
  gemm_into(from_encoder, st.skip_wt_s, y, 1.0f);
  return y;
}

// Head in chunks of tokens: GEMM, LeakyReLU (or LayerNorm), decoder_pred dot, scatter.
Tensor FastTulip::Impl::head(Tensor input, int64_t batch) const {
  const int64_t c0 = cfg.embed_dim;
  const double eps = cfg.layer_norm_eps;
  const Tensor x = torch::layer_norm(input, {c0}, norm_up_w, norm_up_b, eps);
  input = Tensor();
  const int64_t ht = cfg.target_img_size[0], wt = cfg.target_img_size[1], npix = ht * wt, l0 = levels[0].l;
  auto out = torch::empty({batch, 1, ht, wt});
  float* op = out.data_ptr<float>();
  const int64_t rows = x.size(0), chunk = 128, nchunks = (rows + chunk - 1) / chunk, rr = head_r;
  at::parallel_for(0, nchunks, 1, [&](int64_t lo, int64_t hi) {
    c10::InferenceMode guard;
    for (int64_t ch = lo; ch < hi; ++ch) {
      const int64_t r0 = ch * chunk, r1 = std::min(rows, r0 + chunk);
      const auto xc = x.slice(0, r0, r1);
      Tensor y;
      if (cfg.pixel_shuffle) {
        y = linear(xc, head_wt, head_b);
        torch::leaky_relu_(y, 0.01);
        y = y.view({-1, c0});
      } else {
        y = torch::layer_norm(linear(xc, head_wt, Tensor()).view({-1, c0}), {c0}, head_ln_w, head_ln_b, eps);
      }
      const auto v = torch::mv(y, pred_w);
      const float* vp = v.data_ptr<float>();
      for (int64_t row = r0; row < r1; ++row) {
        float* ob = op + (row / l0) * npix;
        const int64_t* px = out_pixel.data() + (row % l0) * rr;
        const float* vr = vp + (row - r0) * rr;
        for (int64_t s = 0; s < rr; ++s) ob[px[s]] = vr[s];
      }
    }
  });
  return out;
}

Tensor FastTulip::Impl::forward(const Tensor& input, bool mc) {
  auto t0 = std::chrono::steady_clock::now();
  const int64_t batch = input.size(0), stages = cfg.num_stages();
  Tensor x = embed(input, mc);
  mark("embed", t0);
  std::vector<Tensor> skips(stages);
  for (int64_t i = 0; i < stages; ++i) {
    skips[i] = x.clone();
    run_stage(x, enc[i], batch, mc);
    mark("enc" + std::to_string(i) + " blocks", t0);
    if (i + 1 == stages) break;
    x = merge(std::move(x), enc[i]);
    mark("enc" + std::to_string(i) + " merge", t0);
  }
  x = up(x, enc.back());
  mark("bottleneck up", t0);
  for (const FStage& st : dec) {
    const std::string name = "dec" + std::to_string(st.level);
    x = skip(x, skips[st.level], st);
    mark(name + " skip", t0);
    run_stage(x, st, batch, mc);
    mark(name + " blocks", t0);
    if (st.has_up) x = up(x, st);
    mark(name + " up", t0);
  }
  x = head(std::move(x), batch);
  mark("head", t0);
  return x;
}

// ---------------------------------------------------------------- FastTulip

Precision parse_precision(const std::string& s) {
  if (s == "auto") return Precision::automatic;
  if (s == "fp32") return Precision::fp32;
  if (s == "bf16") return Precision::bf16;
  throw UsageError("precision must be auto, fp32 or bf16, got '" + s + "'");
}

std::string precision_name(Precision p) {
  switch (p) {
    case Precision::automatic: return "auto";
    case Precision::fp32: return "fp32";
    case Precision::bf16: return "bf16";
  }
  return "?";
}

Precision resolve_precision(Precision p) {
  if (p == Precision::automatic) return kernels::bf16_supported() && kernels::bf16_native() ? Precision::bf16 : Precision::fp32;
  if (p == Precision::bf16 && !kernels::bf16_supported())
    throw UsageError("bf16 inference needs a build with oneDNN (TULIP_WITH_DNNL=ON) and a CPU with AVX-512; this "
                     "one dispatches to " + kernels::cpu_isa() + "; use precision fp32");
  return p;
}

FastTulip::FastTulip(TulipNet net, Precision precision) : net_(std::move(net)), impl_(std::make_unique<Impl>()) {
  impl_->precision = resolve_precision(precision);
  refresh();
}
FastTulip::~FastTulip() = default;
FastTulip::FastTulip(FastTulip&&) noexcept = default;
FastTulip& FastTulip::operator=(FastTulip&&) noexcept = default;

void FastTulip::refresh() {
  impl_->build(*net_);
}

void FastTulip::set_precision(Precision p) {
  const Precision r = resolve_precision(p);
  if (r == impl_->precision) return;
  impl_->precision = r;
  refresh();
}

Precision FastTulip::precision() const { return impl_->precision; }

void FastTulip::set_profiling(bool on) {
  impl_->profiling = on;
  impl_->phases.clear();
}

std::vector<std::pair<std::string, double>> FastTulip::profile() const { return impl_->phases; }

bool FastTulip::accelerated() const { return impl_->ok; }

const ModelConfig& FastTulip::config() const { return net_->config(); }

double FastTulip::flops_per_sample() const { return impl_->flops; }

torch::Tensor FastTulip::forward_plain(const torch::Tensor& x) {
  torch::NoGradGuard no_grad;
  const bool before = net_->mc_dropout();
  net_->set_mc_dropout(mc_);
  torch::Tensor y;
  try {
    y = net_->forward(x);
  } catch (...) {
    net_->set_mc_dropout(before);
    throw;
  }
  net_->set_mc_dropout(before);
  return y;
}

torch::Tensor FastTulip::forward(const torch::Tensor& x) {
  const ModelConfig& c = impl_->cfg;
  if (!impl_->ok || !x.device().is_cpu() || x.scalar_type() != torch::kFloat) return forward_plain(x);
  if (x.dim() != 4 || x.size(1) != c.in_chans || x.size(2) != c.img_size[0] || x.size(3) != c.img_size[1] ||
      x.size(0) < 1) {
    std::string s;
    for (auto d : x.sizes()) s += (s.empty() ? "" : " x ") + std::to_string(d);
    throw UsageError("network input must be B x " + std::to_string(c.in_chans) + " x " +
                     std::to_string(c.img_size[0]) + " x " + std::to_string(c.img_size[1]) + ", got " + s);
  }
  c10::InferenceMode guard;
  return impl_->forward(x, mc_);
}

}  // namespace tulip
