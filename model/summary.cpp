#include "model/summary.h"

namespace tulip {

namespace {

int64_t block_macs(const ModelConfig& cfg, int64_t stage) {
  Size2 g = cfg.stage_resolution(stage), w = cfg.stage_window(stage);
  int64_t t = g[0] * g[1], d = cfg.stage_dim(stage), n = w[0] * w[1];
  int64_t qkv = t * d * 3 * d, attention = 2 * t * n * d, proj = t * d * d, mlp = 2 * t * d * cfg.mlp_hidden(d);
  return qkv + attention + proj + mlp;
}

}  // namespace

ArchSummary summarize(const ModelConfig& cfg) {
  cfg.validate();
  ArchSummary s{};
  int64_t L = cfg.num_stages();
  Size2 g0 = cfg.stage_resolution(0);
  int64_t kw = cfg.circular_padding ? 2 * cfg.patch_size[1] : cfg.patch_size[1];
  s.embed_macs = g0[0] * g0[1] * cfg.embed_dim * cfg.in_chans * cfg.patch_size[0] * kw;
  auto stage = [&](const std::string& name, int64_t i, int64_t extra) {
    StageSummary st{name, cfg.stage_resolution(i), cfg.stage_dim(i), cfg.num_heads[i], cfg.depths[i],
                    cfg.stage_window(i), cfg.stage_shift(i), cfg.depths[i] * block_macs(cfg, i) + extra};
    s.stages.push_back(st);
  };
  for (int64_t i = 0; i < L; ++i) {
    Size2 g = cfg.stage_resolution(i);
    int64_t d = cfg.stage_dim(i);
    // Patch merging: a quarter of the tokens, 4d -> 2d; the bottleneck ends in
    // first_patch_expanding (d -> 2d on every token).
    int64_t resample = i + 1 < L ? (g[0] / 2) * (g[1] / 2) * 4 * d * 2 * d : g[0] * g[1] * d * 2 * d;
    stage("encoder " + std::to_string(i), i, resample);
  }
  for (int64_t j = 0; j + 1 < L; ++j) {
    int64_t k = L - 2 - j;
    Size2 g = cfg.stage_resolution(k);
    int64_t t = g[0] * g[1], d = cfg.stage_dim(k);
    int64_t skip = t * 2 * d * d, up = k > 0 ? t * d * 2 * d : 0;
    stage("decoder " + std::to_string(j) + " (level " + std::to_string(k) + ")", k, skip + up);
  }
  Size2 r = cfg.head_factors();
  int64_t c = cfg.embed_dim;
  s.head_macs = g0[0] * g0[1] * c * c * r[0] * r[1] + cfg.target_img_size[0] * cfg.target_img_size[1] * c;
  s.macs = s.embed_macs + s.head_macs;
  for (auto& st : s.stages) s.macs += st.macs;
  return s;
}

}  // namespace tulip
