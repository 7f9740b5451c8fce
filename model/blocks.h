// Swin Transformer pieces (docs/reference.md, Network): dropout and drop path that can
// sample in eval mode (Monte-Carlo dropout), the MLP, window attention with
// relative position bias, and the (shifted-)window block.
// Tensors are channels-last B x H x W x C.
#pragma once
#include <torch/torch.h>

#include "model/config.h"
#include "model/linear.h"

namespace tulip {

// Dropout whose sampling can be forced on while the module is in eval mode.
class McDropoutImpl : public torch::nn::Module {
 public:
  explicit McDropoutImpl(double p) : p_(p) {}
  torch::Tensor forward(const torch::Tensor& x);
  bool active() const { return p_ > 0 && (is_training() || mc_); }
  void set_mc(bool on) { mc_ = on; }

 private:
  double p_;
  bool mc_ = false;
};
TORCH_MODULE(McDropout);

// Stochastic depth per sample (timm's DropPath), MC-capable like McDropout.
class DropPathImpl : public torch::nn::Module {
 public:
  explicit DropPathImpl(double p) : p_(p) {}
  torch::Tensor forward(const torch::Tensor& x);
  void set_mc(bool on) { mc_ = on; }

 private:
  double p_;
  bool mc_ = false;
};
TORCH_MODULE(DropPath);

class MlpImpl : public torch::nn::Module {
 public:
  MlpImpl(int64_t dim, int64_t hidden, double drop);
  torch::Tensor forward(torch::Tensor x);
  Linear fc1{nullptr}, fc2{nullptr};
  McDropout drop{nullptr};
};
TORCH_MODULE(Mlp);

// Relative position index of a window (docs/reference.md, Network): N x N, N = Mh*Mw.
torch::Tensor relative_position_index(Size2 window);
// Standard Swin region mask for a shifted window on an H x W grid:
// nW x N x N with 0 inside a region and -100 across regions.
torch::Tensor shifted_window_mask(Size2 grid, Size2 window, Size2 shift);

class WindowAttentionImpl : public torch::nn::Module {
 public:
  WindowAttentionImpl(int64_t dim, Size2 window, int64_t heads, bool qkv_bias, double attn_drop, double proj_drop);
  // windows: nW*B x N x C; mask: nW x N x N or undefined.
  torch::Tensor forward(const torch::Tensor& windows, const torch::Tensor& mask);

  torch::Tensor relative_position_bias_table, relative_position_index;
  Linear qkv{nullptr}, proj{nullptr};
  McDropout attn_drop{nullptr}, proj_drop{nullptr};

 private:
  int64_t heads_;
  double scale_;
};
TORCH_MODULE(WindowAttention);

struct BlockOptions {
  int64_t dim, heads;
  Size2 resolution;  // token grid this block runs on
  Size2 window;      // the configured (Mh, Mw): sizes the bias table
  Size2 run_window;  // the window actually used (narrow-stage fallback)
  Size2 shift;       // (0, 0) for plain blocks
  int64_t mlp_hidden;
  bool qkv_bias;
  double drop, attn_drop, drop_path, eps;
};

class SwinBlockImpl : public torch::nn::Module {
 public:
  explicit SwinBlockImpl(const BlockOptions& o);
  torch::Tensor forward(torch::Tensor x);  // B x H x W x C

  torch::nn::LayerNorm norm1{nullptr}, norm2{nullptr};
  WindowAttention attn{nullptr};
  DropPath drop_path{nullptr};
  Mlp mlp{nullptr};

 private:
  BlockOptions o_;
  // Computed from the grid, not part of the reference state dict: the
  // checkpoint code skips buffers named in kNonPersistentBuffer.
  torch::Tensor attn_mask_;
};
TORCH_MODULE(SwinBlock);

inline constexpr const char* kNonPersistentBuffer = "attn_mask";

// Blocks of one stage (plain/shifted alternating) at one token grid.
torch::nn::ModuleList make_blocks(const ModelConfig& cfg, int64_t stage, const std::vector<double>& drop_path);

}  // namespace tulip
