#include "model/lidarsr.h"

#include <cmath>

#include "model/tulip.h"
#include "util/error.h"

namespace tulip {
namespace {

// Keras' he_normal: truncated normal, std sqrt(2 / fan_in), cut at 2 std.
template <class Conv>
void he_normal(Conv& c, int64_t fan_in) {
  const double std = std::sqrt(2.0 / double(fan_in));
  trunc_normal_(c->weight, std, -2 * std, 2 * std);
  torch::NoGradGuard no_grad;
  if (c->bias.defined()) c->bias.zero_();
}

torch::nn::BatchNorm2d keras_bn(int64_t ch) {
  return torch::nn::BatchNorm2d(torch::nn::BatchNormOptions(ch).momentum(0.01).eps(1e-3));
}

}  // namespace

void LidarSrConfig::validate() const {
  const int64_t h = img_size[0], w = img_size[1], H = target_img_size[0], W = target_img_size[1];
  if (h < 1 || w < 1) throw UsageError("LiDAR-SR input size must be positive, got " + size_text(img_size));
  if (W != w) throw UsageError("LiDAR-SR keeps the width: input " + size_text(img_size) + ", output " + size_text(target_img_size));
  if (H <= h || H % h != 0 || ((H / h) & (H / h - 1)) != 0)
    throw UsageError("LiDAR-SR multiplies the rows by a power of two, got " + size_text(img_size) + " -> " +
                     size_text(target_img_size));
  if (H % 16 != 0 || W % 16 != 0)
    throw UsageError("LiDAR-SR pools four times: the output " + size_text(target_img_size) +
                     " needs rows and columns divisible by 16");
  // Bounded so that a checkpoint's config cannot make us allocate an absurd network (the authors': 64).
  if (filters < 1 || filters > 128)
    throw UsageError("LiDAR-SR filters must be in 1..128 (the authors': 64), got " + std::to_string(filters));
  if (!(dropout >= 0 && dropout < 1)) throw UsageError("LiDAR-SR dropout must be in [0, 1), got " + std::to_string(dropout));
}

bool LidarSrConfig::operator==(const LidarSrConfig& o) const {
  return img_size == o.img_size && target_img_size == o.target_img_size && filters == o.filters && dropout == o.dropout;
}

nlohmann::json lidarsr_config_to_json(const LidarSrConfig& c) {
  return {{"img_size", c.img_size}, {"target_img_size", c.target_img_size}, {"filters", c.filters}, {"dropout", c.dropout}};
}

LidarSrConfig lidarsr_config_from_json(const nlohmann::json& j, const std::string& source) {
  return read_config_object<LidarSrConfig>(j, source, "LiDAR-SR", [](LidarSrConfig& c, const std::string& k,
                                                                     const nlohmann::json& v) {
    if (k == "img_size") c.img_size = v.get<Size2>();
    else if (k == "target_img_size") c.target_img_size = v.get<Size2>();
    else if (k == "filters") c.filters = v.get<int64_t>();
    else if (k == "dropout") c.dropout = v.get<double>();
    else return false;
    return true;
  });
}

ConvBlockImpl::ConvBlockImpl(int64_t in, int64_t out) {
  conv1 = register_module("conv1", torch::nn::Conv2d(torch::nn::Conv2dOptions(in, out, 3).padding(1)));
  bn1 = register_module("bn1", keras_bn(out));
  conv2 = register_module("conv2", torch::nn::Conv2d(torch::nn::Conv2dOptions(out, out, 3).padding(1)));
  bn2 = register_module("bn2", keras_bn(out));
  he_normal(conv1, in * 9);
  he_normal(conv2, out * 9);
}

torch::Tensor ConvBlockImpl::forward(torch::Tensor x) {
  x = torch::relu(bn1(conv1(x)));
  return torch::relu(bn2(conv2(x)));
}

UpConvImpl::UpConvImpl(int64_t in, int64_t out, bool cols_too) {
  // Output exactly twice the input along each strided axis ('same' in Keras).
  const int64_t sc = cols_too ? 2 : 1;
  conv = register_module("conv", torch::nn::ConvTranspose2d(torch::nn::ConvTranspose2dOptions(in, out, 3)
                                                                .stride({2, sc})
                                                                .padding(1)
                                                                .output_padding({1, sc - 1})));
  bn = register_module("bn", keras_bn(out));
  he_normal(conv, in * 9);
}

torch::Tensor UpConvImpl::forward(torch::Tensor x) { return torch::relu(bn(conv(x))); }

LidarSrNetImpl::LidarSrNetImpl(const LidarSrConfig& cfg) : cfg_(cfg) {
  cfg_.validate();
  const int64_t f = cfg_.filters;
  rows_up = register_module("rows_up", torch::nn::ModuleList());
  int64_t in = 1;
  for (int64_t r = cfg_.img_size[0]; r < cfg_.target_img_size[0]; r *= 2) {
    rows_up->push_back(UpConv(in, f, /*cols_too=*/false));
    in = f;
  }
  down = register_module("down", torch::nn::ModuleList());
  for (int64_t level = 0; level < 5; ++level) {
    down->push_back(ConvBlock(in, f << level));
    in = f << level;
  }
  up = register_module("up", torch::nn::ModuleList());
  fuse = register_module("fuse", torch::nn::ModuleList());
  for (int64_t level = 3; level >= 0; --level) {
    up->push_back(UpConv(in, f << level, /*cols_too=*/true));
    fuse->push_back(ConvBlock(2 * (f << level), f << level));
    in = f << level;
  }
  head = register_module("head", torch::nn::Conv2d(torch::nn::Conv2dOptions(f, 1, 1)));
  drop = register_module("drop", McDropout(cfg_.dropout));
}

torch::Tensor LidarSrNetImpl::forward(torch::Tensor x) {
  if (x.dim() != 4 || x.size(1) != 1 || x.size(2) != cfg_.img_size[0] || x.size(3) != cfg_.img_size[1])
    throw UsageError("network input must be B x 1 x " + size_text(cfg_.img_size) + ", got " + dims_text(x));
  for (auto& m : *rows_up) x = m->as<UpConv>()->forward(x);
  std::vector<torch::Tensor> skips;
  for (size_t level = 0; level < down->size(); ++level) {
    x = down[level]->as<ConvBlock>()->forward(x);
    if (level + 1 < down->size()) {
      skips.push_back(x);
      x = drop(torch::avg_pool2d(x, 2));
    }
  }
  for (size_t j = 0; j < up->size(); ++j) {
    x = up[j]->as<UpConv>()->forward(x);
    x = drop(torch::cat({x, skips[skips.size() - 1 - j]}, 1));
    x = fuse[j]->as<ConvBlock>()->forward(x);
  }
  return torch::relu(head(x));
}

void LidarSrNetImpl::set_mc_dropout(bool on) {
  mc_ = on;
  drop->set_mc(on);
}

}  // namespace tulip
