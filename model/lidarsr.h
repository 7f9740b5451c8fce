// LiDAR-SR (Shan et al., "Simulation-based lidar super-resolution for ground
// vehicles", 2020): transposed convolutions that multiply the rows, then a
// convolutional U-Net (64..1024 filters, average pooling, dropout after every
// pooling and every skip concatenation) and a ReLU 1x1 head. Works on the
// normalized range (no log1p); its dropout is what MC dropout samples.
// docs/models.md says where ours differs from the authors' Keras code.
#pragma once
#include <torch/torch.h>

#include <nlohmann/json.hpp>
#include <string>

#include "model/blocks.h"
#include "model/network.h"

namespace tulip {

struct LidarSrConfig {
  Size2 img_size{16, 1024};         // low-res input H x W
  Size2 target_img_size{64, 1024};  // output H x W (same width, rows x 2^k)
  int64_t filters = 64;             // of the first level; doubled per level
  double dropout = 0.25;
  // UsageError naming the broken rule.
  void validate() const;
  bool operator==(const LidarSrConfig& o) const;
};
nlohmann::json lidarsr_config_to_json(const LidarSrConfig& c);
LidarSrConfig lidarsr_config_from_json(const nlohmann::json& j, const std::string& source);

// Two 3x3 convolutions, each with batch norm and ReLU (Keras' BN defaults:
// momentum 0.99, epsilon 1e-3).
class ConvBlockImpl : public torch::nn::Module {
 public:
  ConvBlockImpl(int64_t in, int64_t out);
  torch::Tensor forward(torch::Tensor x);
  torch::nn::Conv2d conv1{nullptr}, conv2{nullptr};
  torch::nn::BatchNorm2d bn1{nullptr}, bn2{nullptr};
};
TORCH_MODULE(ConvBlock);

// A 3x3 transposed convolution that doubles rows (stride (2, 1)) or both
// axes (stride 2), with batch norm and ReLU.
class UpConvImpl : public torch::nn::Module {
 public:
  UpConvImpl(int64_t in, int64_t out, bool cols_too);
  torch::Tensor forward(torch::Tensor x);
  torch::nn::ConvTranspose2d conv{nullptr};
  torch::nn::BatchNorm2d bn{nullptr};
};
TORCH_MODULE(UpConv);

class LidarSrNetImpl : public NetworkImpl {
 public:
  // Validates `cfg`; He-normal convolutions (Keras' he_normal) from torch's global generator.
  explicit LidarSrNetImpl(const LidarSrConfig& cfg);
  torch::Tensor forward(torch::Tensor x) override;
  void set_mc_dropout(bool on) override;
  ModelKind kind() const override { return ModelKind::lidarsr; }
  Size2 input_size() const override { return cfg_.img_size; }
  Size2 output_size() const override { return cfg_.target_img_size; }
  bool log_transform() const override { return false; }
  const LidarSrConfig& config() const { return cfg_; }

  torch::nn::ModuleList rows_up{nullptr};  // UpConv (2, 1) per doubling of the rows
  torch::nn::ModuleList down{nullptr};     // 5 ConvBlocks: filters x 1, 2, 4, 8, 16
  torch::nn::ModuleList up{nullptr};       // 4 UpConvs (2, 2)
  torch::nn::ModuleList fuse{nullptr};     // 4 ConvBlocks after each skip concatenation
  torch::nn::Conv2d head{nullptr};
  McDropout drop{nullptr};

 private:
  LidarSrConfig cfg_;
};
TORCH_MODULE(LidarSrNet);

}  // namespace tulip
