#include "model/tulip.h"

#include <cmath>

#include "util/error.h"

namespace tulip {

SwinStageImpl::SwinStageImpl(const ModelConfig& cfg, int64_t level, const std::vector<double>& drop_path, Resample resample) {
  blocks = register_module("blocks", make_blocks(cfg, level, drop_path));
  int64_t dim = cfg.stage_dim(level);
  if (resample == Resample::down) downsample = register_module("downsample", PatchMerging(dim, cfg.layer_norm_eps));
  if (resample == Resample::up)
    upsample = register_module("upsample", PatchUp(dim, cfg.patch_unmerging, cfg.layer_norm_eps));
}

torch::Tensor SwinStageImpl::forward(torch::Tensor x) {
  for (auto& b : *blocks) x = b->as<SwinBlock>()->forward(x);
  if (downsample) x = downsample(x);
  if (upsample) x = upsample(x);
  return x;
}

TulipNetImpl::TulipNetImpl(const ModelConfig& cfg) : cfg_(cfg) {
  cfg.validate();
  int64_t stages = cfg.num_stages();
  if (stages < 2) throw UsageError("invalid TULIP configuration: a U-Net needs at least two stages (depths has one)");
  int64_t total = 0;
  for (auto d : cfg.depths) total += d;
  // linspace(0, drop_path_rate, sum(depths)), sliced per stage.
  std::vector<double> rates(total);
  for (int64_t i = 0; i < total; ++i)
    rates[i] = total == 1 ? 0.0 : cfg.drop_path_rate * static_cast<double>(i) / static_cast<double>(total - 1);
  auto slice = [&](int64_t stage) {
    int64_t start = 0;
    for (int64_t i = 0; i < stage; ++i) start += cfg.depths[i];
    return std::vector<double>(rates.begin() + start, rates.begin() + start + cfg.depths[stage]);
  };

  pos_drop = register_module("pos_drop", McDropout(cfg.drop_rate));
  layers = register_module("layers", torch::nn::ModuleList());
  for (int64_t i = 0; i < stages; ++i)
    layers->push_back(SwinStage(cfg, i, slice(i), i + 1 < stages ? SwinStageImpl::Resample::down : SwinStageImpl::Resample::none));
  layers_up = register_module("layers_up", torch::nn::ModuleList());
  for (int64_t j = 0; j + 1 < stages; ++j) {
    int64_t k = stages - 2 - j;
    layers_up->push_back(SwinStage(cfg, k, slice(k), k > 0 ? SwinStageImpl::Resample::up : SwinStageImpl::Resample::none));
  }
  first_patch_expanding = register_module(
      "first_patch_expanding", PatchUp(cfg.stage_dim(stages - 1), cfg.patch_unmerging, cfg.layer_norm_eps));
  skip_connection_layers = register_module("skip_connection_layers", torch::nn::ModuleList());
  for (int64_t j = 0; j + 1 < stages; ++j) {
    int64_t d = cfg.stage_dim(stages - 2 - j);
    skip_connection_layers->push_back(Linear(2 * d, d));
  }
  norm_up = register_module(
      "norm_up", torch::nn::LayerNorm(torch::nn::LayerNormOptions({cfg.embed_dim}).eps(cfg.layer_norm_eps)));
  patch_embed = register_module("patch_embed", PatchEmbed(cfg));
  decoder_pred = register_module(
      "decoder_pred", torch::nn::Conv2d(torch::nn::Conv2dOptions(cfg.embed_dim, 1, 1).bias(false)));
  if (cfg.pixel_shuffle)
    ps_head = register_module("ps_head", PixelShuffleHead(cfg.embed_dim, cfg.head_factors()));
  else
    final_patch_expanding = register_module(
        "final_patch_expanding", FinalPatchExpand(cfg.embed_dim, cfg.head_factors(), cfg.layer_norm_eps));
  init_weights(*this);
}

torch::Tensor TulipNetImpl::forward(torch::Tensor x) {
  if (x.dim() != 4 || x.size(1) != cfg_.in_chans || x.size(2) != cfg_.img_size[0] || x.size(3) != cfg_.img_size[1])
    throw UsageError("network input must be B x " + std::to_string(cfg_.in_chans) + " x " +
                     std::to_string(cfg_.img_size[0]) + " x " + std::to_string(cfg_.img_size[1]) + ", got " +
                     dims_text(x));
  x = pos_drop(patch_embed(x));
  std::vector<torch::Tensor> skips;
  for (auto& layer : *layers) {
    skips.push_back(x);
    x = layer->as<SwinStage>()->forward(x);
  }
  x = first_patch_expanding(x);
  int64_t stages = cfg_.num_stages();
  for (int64_t j = 0; j + 1 < stages; ++j) {
    x = torch::cat({x, skips[stages - 2 - j]}, -1);
    x = skip_connection_layers[j]->as<Linear>()->forward(x);
    x = layers_up[j]->as<SwinStage>()->forward(x);
  }
  x = norm_up(x);
  return ps_head ? ps_head(x, decoder_pred->weight) : final_patch_expanding(x, decoder_pred->weight);
}

void TulipNetImpl::set_mc_dropout(bool on) {
  mc_ = on;
  for (auto& m : modules(/*include_self=*/false)) {
    if (auto d = std::dynamic_pointer_cast<McDropoutImpl>(m)) d->set_mc(on);
    if (auto d = std::dynamic_pointer_cast<DropPathImpl>(m)) d->set_mc(on);
  }
}

TulipNet make_tulip(const ModelConfig& cfg, uint64_t seed) {
  torch::manual_seed(seed);
  return TulipNet(cfg);
}

void trunc_normal_(torch::Tensor t, double std, double lo, double hi) {
  if (weight_init_skipped()) return;
  torch::NoGradGuard no_grad;
  auto cdf = [](double x) { return (1.0 + std::erf(x / std::sqrt(2.0))) / 2.0; };
  double l = cdf(lo / std), u = cdf(hi / std);
  t.uniform_(2 * l - 1, 2 * u - 1);
  t.erfinv_();
  t.mul_(std * std::sqrt(2.0));
  t.clamp_(lo, hi);
}

void init_weights(torch::nn::Module& net) {
  torch::NoGradGuard no_grad;
  // Not include_self: this runs inside the constructor, before a shared_ptr owns the net.
  for (auto& m : net.modules(/*include_self=*/false)) {
    if (auto lin = std::dynamic_pointer_cast<LinearImpl>(m)) {
      trunc_normal_(lin->weight, 0.02);
      if (lin->bias.defined()) lin->bias.zero_();
    } else if (auto ln = std::dynamic_pointer_cast<torch::nn::LayerNormImpl>(m)) {
      ln->weight.fill_(1.0);
      ln->bias.zero_();
    } else if (auto attn = std::dynamic_pointer_cast<WindowAttentionImpl>(m)) {
      trunc_normal_(attn->relative_position_bias_table, 0.02);
    }
  }
}


torch::Tensor pixel_loss(const torch::Tensor& pred, const torch::Tensor& target, bool log_transform) {
  if (!log_transform) return mean_abs_error(pred, target);
  return (torch::expm1(pred) - torch::expm1(target)).abs().mean();
}

}  // namespace tulip
