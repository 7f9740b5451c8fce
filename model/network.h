// What every upsampling network offers the training and inference code:
// TULIP, LiDAR-SR (Shan et al. 2020) and ILN (Kwon et al. 2022) all take a
// network-space low-res image B x 1 x h x W and give B x 1 x H x W.
#pragma once
#include <torch/torch.h>

#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "model/config.h"
#include "util/error.h"

namespace tulip {

enum class ModelKind { tulip, lidarsr, iln };
std::string kind_name(ModelKind k);
// UsageError naming the allowed values.
ModelKind parse_kind(const std::string& name);
std::vector<std::string> kind_names();

using NamedTensors = std::vector<std::pair<std::string, torch::Tensor>>;

class NetworkImpl : public torch::nn::Module {
 public:
  // B x 1 x h x W -> B x 1 x H x W in network space (UsageError on a wrong shape).
  virtual torch::Tensor forward(torch::Tensor x) = 0;
  // Monte-Carlo dropout: the dropout layers sample even in eval mode.
  virtual void set_mc_dropout(bool on) = 0;
  bool mc_dropout() const { return mc_; }
  // The training objective on a batch (x network input, y network-space
  // target): L1 on the output unless a model trains otherwise.
  virtual torch::Tensor training_loss(const torch::Tensor& x, const torch::Tensor& y);

  virtual ModelKind kind() const = 0;
  virtual Size2 input_size() const = 0;
  virtual Size2 output_size() const = 0;
  // Network space is log1p of the normalized range (else the normalized range).
  virtual bool log_transform() const = 0;

  // Parameters then persistent buffers of each module, PyTorch's state-dict
  // order and names.
  virtual NamedTensors state_dict() const;
  int64_t parameter_count() const;

 protected:
  bool mc_ = false;
};

// A shared handle of any network; a TulipNet (or other holder) converts to it.
class Network : public torch::nn::ModuleHolder<NetworkImpl> {
 public:
  Network(std::nullptr_t) : ModuleHolder(nullptr) {}
  Network(std::shared_ptr<NetworkImpl> p) : ModuleHolder(std::move(p)) {}
  template <class M, class = std::enable_if_t<std::is_base_of_v<NetworkImpl, M>>>
  Network(const torch::nn::ModuleHolder<M>& m) : ModuleHolder(std::shared_ptr<NetworkImpl>(m.ptr())) {}
};

// mean |pred - target|.
torch::Tensor mean_abs_error(const torch::Tensor& pred, const torch::Tensor& target);

// True for "tulip", "lidarsr" and "iln".
bool is_kind_name(const std::string& name);

// A `what` config (e.g. "ILN") from a JSON object: `read(config, key, value)`
// sets one key and returns false for an unknown one; then validate(). Every
// failure is a DataError naming `source`.
template <class Config, class Read>
Config read_config_object(const nlohmann::json& j, const std::string& source, const std::string& what, Read read) {
  if (!j.is_object()) throw file_error(source, what + " config must be an object");
  Config c;
  try {
    for (auto& [k, v] : j.items())
      if (!read(c, k, v)) throw file_error(source, "unknown " + what + " config key '" + k + "'");
  } catch (const nlohmann::json::exception& e) {
    throw file_error(source, what + " config: " + e.what());
  }
  try {
    c.validate();
  } catch (const UsageError& e) {
    throw file_error(source, e.what());
  }
  return c;
}

// "2 x 1 x 16 x 1024": a tensor's shape for messages.
std::string dims_text(const torch::Tensor& t);

// Parameters then persistent buffers of each submodule of `m` (PyTorch's order).
NamedTensors module_state_dict(const torch::nn::Module& m);

}  // namespace tulip
