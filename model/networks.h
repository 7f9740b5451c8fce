// Every network kind behind one description: which model, its
// configuration, how to build it and how a checkpoint names it.
#pragma once
#include <nlohmann/json.hpp>
#include <string>

#include "model/config.h"
#include "model/iln.h"
#include "model/lidarsr.h"
#include "model/network.h"
#include "model/tulip.h"

namespace tulip {

struct NetworkSpec {
  ModelKind kind = ModelKind::tulip;
  ModelConfig tulip;      // kind == tulip
  LidarSrConfig lidarsr;  // kind == lidarsr
  IlnConfig iln;          // kind == iln

  NetworkSpec() = default;
  NetworkSpec(const ModelConfig& c) : tulip(c) {}  // a TULIP config is a spec
  NetworkSpec(const LidarSrConfig& c) : kind(ModelKind::lidarsr), lidarsr(c) {}
  NetworkSpec(const IlnConfig& c) : kind(ModelKind::iln), iln(c) {}

  Size2 low() const;   // input H x W
  Size2 high() const;  // output H x W
  bool log_transform() const;
  void set_sizes(Size2 low, Size2 high);
  void validate() const;  // UsageError naming the broken rule
  std::string name() const { return kind_name(kind); }
};

// {"kind": "lidarsr", "config": {...}}; spec_from_json takes the same (and
// DataError naming `source` on anything wrong).
nlohmann::json spec_to_json(const NetworkSpec& s);
NetworkSpec spec_from_json(const nlohmann::json& j, const std::string& source);

// The default configuration of `kind` at the given sizes (TULIP: `tulip_preset`).
NetworkSpec default_spec(ModelKind kind, Size2 low, Size2 high, const std::string& tulip_preset = "tulip_base");

// torch::manual_seed(seed), then construct: the same seed gives the same weights.
Network make_network(const NetworkSpec& s, uint64_t seed);
// Built from the spec without seeding (weights from torch's generator as it stands).
Network build_network(const NetworkSpec& s);
// The spec a network was built from.
NetworkSpec spec_of(const NetworkImpl& net);

}  // namespace tulip
