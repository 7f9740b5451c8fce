// Patch operations (docs/reference.md, Network): embedding, merging (down),
// unmerging/expanding (up), and the two output heads. Channels-last tensors.
#pragma once
#include <torch/torch.h>

#include "model/config.h"
#include "model/linear.h"

namespace tulip {

// Pixel shuffle with separate height and width factors, read from channels-last
// tokens B x H x W x (C*rh*rw): channel c*rh*rw + i*rw + j goes to pixel (i, j)
// of channel c, as PixelShuffle(r) does when rh == rw == r. Returns
// B x C x H*rh x W*rw (channels_first) or B x H*rh x W*rw x C.
torch::Tensor pixel_shuffle_tokens(const torch::Tensor& y, int64_t rh, int64_t rw, bool channels_first);
// Channels-last 'b h w (rh rw c) -> b (h rh) (w rw) c'.
torch::Tensor expand_rearrange(const torch::Tensor& x, int64_t rh, int64_t rw);

// B x in_chans x H x W -> B x H/ph x W/pw x C.
class PatchEmbedImpl : public torch::nn::Module {
 public:
  explicit PatchEmbedImpl(const ModelConfig& cfg);
  torch::Tensor forward(torch::Tensor x);
  torch::nn::Conv2d proj{nullptr};
  torch::nn::LayerNorm norm{nullptr};

 private:
  int64_t pad_;  // circular padding on each side of W (0 = none)
};
TORCH_MODULE(PatchEmbed);

// B x H x W x d -> B x H/2 x W/2 x 2d.
class PatchMergingImpl : public torch::nn::Module {
 public:
  PatchMergingImpl(int64_t dim, double eps);
  torch::Tensor forward(const torch::Tensor& x);
  torch::nn::LayerNorm norm{nullptr};
  Linear reduction{nullptr};
};
TORCH_MODULE(PatchMerging);

// B x H x W x d -> B x 2H x 2W x d/2: patch unmerging (1x1 conv + pixel
// shuffle) or, without it, Swin-Unet's patch expanding (linear + norm).
class PatchUpImpl : public torch::nn::Module {
 public:
  PatchUpImpl(int64_t dim, bool unmerging, double eps);
  torch::Tensor forward(const torch::Tensor& x);

 private:
  torch::nn::Conv2d conv_{nullptr};
  Linear linear_{nullptr};
  torch::nn::LayerNorm norm_{nullptr};
};
TORCH_MODULE(PatchUp);

// The heads end in decoder_pred, a 1x1 convolution to one channel; they take
// its weight (1 x C x 1 x 1) and apply it to each token before the shuffle:
// the full-resolution C-channel image is never built, and the product is a
// GEMM, not a one-output convolution (slow in LibTorch 1.13, in bf16 most).

// Pixel-shuffle head: B x H x W x C -> B x 1 x rh*H x rw*W.
class PixelShuffleHeadImpl : public torch::nn::Module {
 public:
  PixelShuffleHeadImpl(int64_t dim, Size2 factors);
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& pred_weight);
  torch::nn::Sequential conv_expand{nullptr};

 private:
  Size2 r_;
};
TORCH_MODULE(PixelShuffleHead);

// Final patch expanding head (no pixel shuffle): same shapes.
class FinalPatchExpandImpl : public torch::nn::Module {
 public:
  FinalPatchExpandImpl(int64_t dim, Size2 factors, double eps);
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& pred_weight);
  Linear expand{nullptr};
  torch::nn::LayerNorm norm{nullptr};

 private:
  Size2 r_;
};
TORCH_MODULE(FinalPatchExpand);

}  // namespace tulip
