// ILN, the Implicit LiDAR Network (Kwon et al., "Implicit LiDAR network:
// LiDAR super-resolution via interpolation weight prediction", 2022): an
// EDSR encoder of the low-res image (3x3 convolutions padded by replicating
// rows and wrapping columns), then, for any query direction, a small
// transformer over the four measured neighbours (their features plus an
// embedding of the offset to each) that predicts interpolation weights; the
// output is the weighted sum of the neighbours' ranges. One model answers any
// output size (set_output_size). docs/models.md says where ours differs.
#pragma once
#include <torch/torch.h>

#include <nlohmann/json.hpp>
#include <string>

#include "model/blocks.h"
#include "model/network.h"

namespace tulip {

struct IlnConfig {
  Size2 img_size{16, 1024};         // low-res input H x W
  Size2 target_img_size{64, 1024};  // output H x W of forward(); any size works
  int64_t resblocks = 16, features = 64;  // EDSR encoder
  int64_t depth = 2, heads = 8;           // weight transformer (the authors' iln_2d)
  double dropout = 0.1;
  int64_t train_queries = 16384;  // target pixels drawn per image for the training loss
  void validate() const;          // UsageError naming the broken rule
  bool operator==(const IlnConfig& o) const;
};
nlohmann::json iln_config_to_json(const IlnConfig& c);
IlnConfig iln_config_from_json(const nlohmann::json& j, const std::string& source);

// 3x3 convolution, rows padded by replication and columns wrapped (360°).
class RangeConvImpl : public torch::nn::Module {
 public:
  RangeConvImpl(int64_t in, int64_t out);
  torch::Tensor forward(const torch::Tensor& x);
  torch::nn::Conv2d conv{nullptr};
};
TORCH_MODULE(RangeConv);

class ResBlockImpl : public torch::nn::Module {
 public:
  explicit ResBlockImpl(int64_t ch);
  torch::Tensor forward(const torch::Tensor& x);
  RangeConv conv1{nullptr}, conv2{nullptr};
};
TORCH_MODULE(ResBlock);

// Pre-norm attention + feed-forward over the neighbour tokens (N x 4 x D).
class WeightLayerImpl : public torch::nn::Module {
 public:
  WeightLayerImpl(int64_t dim, int64_t heads, double dropout);
  torch::Tensor forward(torch::Tensor x);
  torch::nn::LayerNorm norm1{nullptr}, norm2{nullptr};
  torch::nn::Linear qkv{nullptr}, proj{nullptr}, fc1{nullptr}, fc2{nullptr};
  McDropout drop{nullptr};

 private:
  int64_t heads_;
};
TORCH_MODULE(WeightLayer);

// Where each output pixel looks in the low-res grid: its four neighbours'
// flat indices (N x Q x 4 for one image: Q x 4) and offsets (Q x 4 x 2).
struct QueryNeighbours {
  torch::Tensor index;   // int64, row * W + col of the low-res grid
  torch::Tensor offset;  // float, 2 x (query - neighbour) in cells (ILN's scaling)
};
// Output pixel (i, c) of an H x W image sits at low-res row i * h / H (so
// rows 0, f, 2f, ... fall on the measured rows) and column (c + 0.5) * w / W - 0.5;
// neighbours are the two rows around it (clamped) and the two columns
// (wrapped). `rows`/`cols` are the query positions (float, Q each).
QueryNeighbours query_neighbours(const torch::Tensor& rows, const torch::Tensor& cols, Size2 low);
// The positions of every pixel of an H x W output, row-major.
std::pair<torch::Tensor, torch::Tensor> output_positions(Size2 low, Size2 out);

class IlnNetImpl : public NetworkImpl {
 public:
  explicit IlnNetImpl(const IlnConfig& cfg);
  // Every pixel of the configured output size.
  torch::Tensor forward(torch::Tensor x) override;
  // B x 1 x h x W and query positions (Q rows, Q cols, as output_positions)
  // -> B x Q predictions, network space.
  torch::Tensor query(const torch::Tensor& x, const torch::Tensor& rows, const torch::Tensor& cols);
  // L1 on train_queries target pixels drawn per image (torch's generator).
  torch::Tensor training_loss(const torch::Tensor& x, const torch::Tensor& y) override;
  void set_mc_dropout(bool on) override;
  // ILN at another scale: forward() then answers `out` (UsageError if not positive).
  void set_output_size(Size2 out);

  ModelKind kind() const override { return ModelKind::iln; }
  Size2 input_size() const override { return cfg_.img_size; }
  Size2 output_size() const override { return cfg_.target_img_size; }
  bool log_transform() const override { return false; }
  const IlnConfig& config() const { return cfg_; }

  RangeConv head_conv{nullptr}, body_conv{nullptr};
  torch::nn::ModuleList body{nullptr};  // ResBlocks
  torch::nn::Sequential pos_embedding{nullptr};
  torch::nn::ModuleList layers{nullptr};  // WeightLayers
  torch::nn::LayerNorm head_norm{nullptr};
  torch::nn::Linear weight_head{nullptr};

  // B x 1 x h x W -> B x features x h x W (the EDSR encoder).
  torch::Tensor encode(const torch::Tensor& x);

 private:
  torch::Tensor interpolate(const torch::Tensor& feat, const torch::Tensor& x, const QueryNeighbours& q);
  IlnConfig cfg_;
};
TORCH_MODULE(IlnNet);

}  // namespace tulip
