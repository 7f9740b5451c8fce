// The network a training run builds, from what its user asked for: a TULIP
// preset, a config file, a run config's model_config, the checkpoint it
// fine-tunes or resumes; then single fields changed. The CLI (`tulip train`)
// and C++ callers assemble a run the same way.
#pragma once
#include <cstdint>
#include <optional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "model/networks.h"

namespace tulip {

// TULIP fields to change after the base architecture is chosen (unset: keep).
struct TulipOverrides {
  std::vector<int> window, patch;  // 2 values each
  int embed_dim = 0;
  std::vector<int> depths, heads;
  double drop_path = -1, drop = -1, attn_drop = -1;
  bool plain_patch_embedding = false;   // no circular padding
  bool patch_expanding = false;         // instead of unmerging
  bool expanding_head = false;          // instead of pixel shuffle
  bool no_log = false;                  // train on normalized range

  bool any() const;
};

struct ArchitectureRequest {
  ModelKind kind = ModelKind::tulip;
  std::string preset;                      // TULIP preset name ("" = tulip_base)
  std::string config_file;                 // TULIP config JSON
  std::optional<nlohmann::json> config;    // a run config's model_config (any kind)
  std::string config_source;               // the run config file `config` came from
  std::string init;                        // fine-tuning: start from this checkpoint's architecture
  std::string resume;                      // resuming: this checkpoint's network (baselines)
  std::optional<NetworkSpec> resumed;      // the resumed checkpoint's network, when already read
  TulipOverrides tulip;                    // TULIP only
  double dropout = -1;                     // the baselines' dropout (>= 0: set)
};

struct Architecture {
  NetworkSpec spec;
  std::string name;  // preset, config file, checkpoint or kind: for run.json
};

// The network at the data's sizes (low -> high). UsageError when TULIP's
// preset, config file or fields are asked of another kind; DataError naming
// the checkpoint when it holds no network of the kind.
Architecture training_architecture(const ArchitectureRequest& r, Size2 low, Size2 high);

}  // namespace tulip
