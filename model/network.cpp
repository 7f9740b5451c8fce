#include "model/network.h"

#include <algorithm>

#include "model/blocks.h"
#include "util/error.h"

namespace tulip {

std::string kind_name(ModelKind k) {
  switch (k) {
    case ModelKind::tulip: return "tulip";
    case ModelKind::lidarsr: return "lidarsr";
    case ModelKind::iln: return "iln";
  }
  return "?";
}

std::vector<std::string> kind_names() { return {"tulip", "lidarsr", "iln"}; }

ModelKind parse_kind(const std::string& name) {
  for (ModelKind k : {ModelKind::tulip, ModelKind::lidarsr, ModelKind::iln})
    if (kind_name(k) == name) return k;
  throw UsageError("unknown model '" + name + "' (tulip, lidarsr or iln)");
}

bool is_kind_name(const std::string& name) {
  const auto kinds = kind_names();
  return std::find(kinds.begin(), kinds.end(), name) != kinds.end();
}

torch::Tensor mean_abs_error(const torch::Tensor& pred, const torch::Tensor& target) { return (pred - target).abs().mean(); }

torch::Tensor NetworkImpl::training_loss(const torch::Tensor& x, const torch::Tensor& y) {
  return mean_abs_error(forward(x).to(torch::kFloat32), y);
}

std::string dims_text(const torch::Tensor& t) {
  std::string s;
  for (auto d : t.sizes()) s += (s.empty() ? "" : " x ") + std::to_string(d);
  return s;
}

NamedTensors module_state_dict(const torch::nn::Module& m) {
  NamedTensors out;
  auto add = [&](const std::string& prefix, const torch::nn::Module& mod) {
    for (auto& p : mod.named_parameters(false)) out.emplace_back(prefix + p.key(), p.value());
    for (auto& b : mod.named_buffers(false))
      if (b.key() != kNonPersistentBuffer) out.emplace_back(prefix + b.key(), b.value());
  };
  add("", m);
  for (auto& item : m.named_modules(std::string(), /*include_self=*/false)) add(item.key() + ".", *item.value());
  return out;
}

NamedTensors NetworkImpl::state_dict() const { return module_state_dict(*this); }

int64_t NetworkImpl::parameter_count() const {
  int64_t n = 0;
  for (auto& p : parameters()) n += p.numel();
  return n;
}

}  // namespace tulip
