// The TULIP network (docs/reference.md, Network): a Swin U-Net over range images with row
// patches, rectangular windows, patch unmerging and a pixel-shuffle head.
// Submodule names give the reference's state-dict keys.
#pragma once
#include <torch/torch.h>

#include <string>
#include <utility>
#include <vector>

#include "model/blocks.h"
#include "model/config.h"
#include "model/network.h"
#include "model/patch.h"

namespace tulip {

// One encoder stage (blocks + `downsample`) or decoder stage (blocks +
// `upsample`); the last of each has no resampling.
class SwinStageImpl : public torch::nn::Module {
 public:
  enum class Resample { none, down, up };
  SwinStageImpl(const ModelConfig& cfg, int64_t level, const std::vector<double>& drop_path, Resample resample);
  torch::Tensor forward(torch::Tensor x);
  torch::nn::ModuleList blocks{nullptr};
  PatchMerging downsample{nullptr};
  PatchUp upsample{nullptr};
};
TORCH_MODULE(SwinStage);

class TulipNetImpl : public NetworkImpl {
 public:
  // Validates `cfg` (UsageError with the rule and nearest working sizes) and
  // initializes weights as the reference (docs/reference.md, Network) from torch's global generator: call
  // torch::manual_seed(seed) first (or use make_tulip) for a fixed init.
  explicit TulipNetImpl(const ModelConfig& cfg);
  // B x in_chans x H x W -> B x 1 x Ht x Wt (UsageError on a wrong shape).
  torch::Tensor forward(torch::Tensor x) override;

  // Monte-Carlo dropout: Dropout and DropPath sample even in eval mode.
  void set_mc_dropout(bool on) override;

  ModelKind kind() const override { return ModelKind::tulip; }
  Size2 input_size() const override { return cfg_.img_size; }
  Size2 output_size() const override { return cfg_.target_img_size; }
  bool log_transform() const override { return cfg_.log_transform; }
  const ModelConfig& config() const { return cfg_; }

  McDropout pos_drop{nullptr};
  torch::nn::ModuleList layers{nullptr}, layers_up{nullptr}, skip_connection_layers{nullptr};
  PatchUp first_patch_expanding{nullptr};
  torch::nn::LayerNorm norm_up{nullptr};
  PatchEmbed patch_embed{nullptr};
  torch::nn::Conv2d decoder_pred{nullptr};
  PixelShuffleHead ps_head{nullptr};
  FinalPatchExpand final_patch_expanding{nullptr};

 private:
  ModelConfig cfg_;
};
TORCH_MODULE(TulipNet);

// torch::manual_seed(seed), then construct: the same seed gives the same weights.
TulipNet make_tulip(const ModelConfig& cfg, uint64_t seed);

// The reference's init: Linear weights and bias tables truncated normal (std 0.02,
// cut at ±2), Linear biases 0, LayerNorm 1/0, convolutions left at PyTorch's default.
void init_weights(torch::nn::Module& net);
// Skipped under SkipWeightInit (model/linear.h): an erfinv per weight, about
// a second for tulip_base, that a checkpoint would overwrite.
void trunc_normal_(torch::Tensor t, double std, double lo = -2.0, double hi = 2.0);

// mean |expm1(pred) - expm1(target)| with log_transform, else mean_abs_error.
torch::Tensor pixel_loss(const torch::Tensor& pred, const torch::Tensor& target, bool log_transform);

}  // namespace tulip
