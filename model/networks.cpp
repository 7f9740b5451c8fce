#include "model/networks.h"

#include "util/error.h"

namespace tulip {

Size2 NetworkSpec::low() const {
  switch (kind) {
    case ModelKind::lidarsr: return lidarsr.img_size;
    case ModelKind::iln: return iln.img_size;
    default: return tulip.img_size;
  }
}

Size2 NetworkSpec::high() const {
  switch (kind) {
    case ModelKind::lidarsr: return lidarsr.target_img_size;
    case ModelKind::iln: return iln.target_img_size;
    default: return tulip.target_img_size;
  }
}

bool NetworkSpec::log_transform() const { return kind == ModelKind::tulip && tulip.log_transform; }

void NetworkSpec::set_sizes(Size2 l, Size2 h) {
  switch (kind) {
    case ModelKind::lidarsr: lidarsr.img_size = l, lidarsr.target_img_size = h; break;
    case ModelKind::iln: iln.img_size = l, iln.target_img_size = h; break;
    default: tulip.img_size = l, tulip.target_img_size = h;
  }
}

void NetworkSpec::validate() const {
  switch (kind) {
    case ModelKind::lidarsr: lidarsr.validate(); break;
    case ModelKind::iln: iln.validate(); break;
    default: tulip.validate();
  }
}

nlohmann::json spec_to_json(const NetworkSpec& s) {
  nlohmann::json c = s.kind == ModelKind::lidarsr ? lidarsr_config_to_json(s.lidarsr)
                     : s.kind == ModelKind::iln   ? iln_config_to_json(s.iln)
                                                  : config_to_json(s.tulip);
  return {{"kind", s.name()}, {"config", c}};
}

NetworkSpec spec_from_json(const nlohmann::json& j, const std::string& source) {
  if (!j.is_object() || !j.contains("kind") || !j["kind"].is_string() || !j.contains("config"))
    throw file_error(source, "a network description needs 'kind' (a string) and 'config'");
  ModelKind kind;
  try {
    kind = parse_kind(j["kind"].get<std::string>());
  } catch (const UsageError& e) {
    throw file_error(source, e.what());
  }
  const nlohmann::json& c = j["config"];
  switch (kind) {
    case ModelKind::lidarsr: return lidarsr_config_from_json(c, source);
    case ModelKind::iln: return iln_config_from_json(c, source);
    default: return config_from_json(c, source);
  }
}

NetworkSpec default_spec(ModelKind kind, Size2 low, Size2 high, const std::string& tulip_preset) {
  NetworkSpec s;
  s.kind = kind;
  if (kind == ModelKind::tulip) s.tulip = preset(tulip_preset, low, high);
  s.set_sizes(low, high);
  return s;
}

Network build_network(const NetworkSpec& s) {
  switch (s.kind) {
    case ModelKind::lidarsr: return LidarSrNet(s.lidarsr);
    case ModelKind::iln: return IlnNet(s.iln);
    default: return TulipNet(s.tulip);
  }
}

Network make_network(const NetworkSpec& s, uint64_t seed) {
  torch::manual_seed(seed);
  return build_network(s);
}

NetworkSpec spec_of(const NetworkImpl& net) {
  if (auto* t = dynamic_cast<const TulipNetImpl*>(&net)) return t->config();
  if (auto* l = dynamic_cast<const LidarSrNetImpl*>(&net)) return l->config();
  if (auto* i = dynamic_cast<const IlnNetImpl*>(&net)) return i->config();
  throw UsageError("unknown network type");
}

}  // namespace tulip
