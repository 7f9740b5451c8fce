#include "train/architecture.h"

#include "model/checkpoint.h"
#include "model/config.h"
#include "train/state.h"
#include "util/error.h"

namespace tulip {
namespace {

void apply(const TulipOverrides& t, ModelConfig& m) {
  if (!t.window.empty()) m.window_size = {t.window[0], t.window[1]};
  if (!t.patch.empty()) m.patch_size = {t.patch[0], t.patch[1]};
  if (t.embed_dim > 0) m.embed_dim = t.embed_dim;
  if (!t.depths.empty()) m.depths.assign(t.depths.begin(), t.depths.end());
  if (!t.heads.empty()) m.num_heads.assign(t.heads.begin(), t.heads.end());
  if (t.drop_path >= 0) m.drop_path_rate = t.drop_path;
  if (t.drop >= 0) m.drop_rate = t.drop;
  if (t.attn_drop >= 0) m.attn_drop_rate = t.attn_drop;
  if (t.plain_patch_embedding) m.circular_padding = false;
  if (t.patch_expanding) m.patch_unmerging = false;
  if (t.expanding_head) m.pixel_shuffle = false;
  if (t.no_log) m.log_transform = false;
}

// TULIP: the config (file or run config), the fine-tuned checkpoint's, or a
// preset; a preset or checkpoint takes the data's sizes, a config keeps its own.
Architecture tulip_architecture(const ArchitectureRequest& r, Size2 low, Size2 high) {
  Architecture a;
  if (r.config) {
    a.spec = config_from_json(*r.config, r.config_source + " (model_config)");
    a.name = r.config_source;
  } else if (!r.config_file.empty()) {
    a.spec = load_config(r.config_file);
    a.name = r.config_file;
  } else if (!r.init.empty() && r.preset.empty()) {
    const Checkpoint ck = read_checkpoint(r.init);
    if (!ck.config) throw file_error(r.init, "has no TULIP architecture to start from; give a config or another model kind");
    a.spec = *ck.config;
    a.name = r.init;
  } else {
    const std::string p = r.preset.empty() ? "tulip_base" : r.preset;
    a.spec = preset(p, low, high);
    a.name = p;
  }
  if (!r.config && r.config_file.empty()) a.spec.set_sizes(low, high);
  apply(r.tulip, a.spec.tulip);
  return a;
}

// LiDAR-SR or ILN: their authors' defaults, a run config's, or the checkpoint's, at the data's sizes.
Architecture baseline_architecture(const ArchitectureRequest& r, Size2 low, Size2 high) {
  if (!r.preset.empty() || !r.config_file.empty() || r.tulip.any())
    throw UsageError("a preset, a config file and the architecture fields are TULIP's; " + kind_name(r.kind) +
                     " takes its authors' architecture (only its dropout can be set)");
  Architecture a;
  if (r.config) {
    a.spec = spec_from_json({{"kind", kind_name(r.kind)}, {"config", *r.config}}, r.config_source + " (model_config)");
  } else if (!r.init.empty() || !r.resume.empty()) {
    const std::string from = r.resume.empty() ? r.init : resume_path(r.resume);
    const std::optional<NetworkSpec> saved =
        r.resume.empty() || !r.resumed ? read_checkpoint(from).network : r.resumed;
    if (!saved || saved->kind != r.kind) throw file_error(from, "is not a " + kind_name(r.kind) + " checkpoint");
    a.spec = *saved;
  } else {
    a.spec = default_spec(r.kind, low, high);
  }
  a.spec.set_sizes(low, high);
  a.name = kind_name(r.kind);
  if (r.dropout >= 0) (r.kind == ModelKind::lidarsr ? a.spec.lidarsr.dropout : a.spec.iln.dropout) = r.dropout;
  return a;
}

}  // namespace

bool TulipOverrides::any() const {
  return !window.empty() || !patch.empty() || embed_dim > 0 || !depths.empty() || !heads.empty() || drop_path >= 0 ||
         attn_drop >= 0 || plain_patch_embedding || patch_expanding || expanding_head || no_log;
}

Architecture training_architecture(const ArchitectureRequest& r, Size2 low, Size2 high) {
  Architecture a = r.kind == ModelKind::tulip ? tulip_architecture(r, low, high) : baseline_architecture(r, low, high);
  a.spec.validate();
  return a;
}

}  // namespace tulip
