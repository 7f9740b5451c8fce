// torch.save-compatible checkpoint files: a zip archive `<name>/data.pkl`
// (pickle protocol 2), `<name>/data/<key>` raw storages, `<name>/version`.
// Reads the reference's {model, optimizer, epoch, scaler, args} files and
// plain state-dict files; writes files Python's torch.load opens.
#pragma once
#include <torch/torch.h>

#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "model/config.h"
#include "serialize/archive.h"
#include "serialize/pickle.h"
#include "model/networks.h"
#include "model/tulip.h"

namespace tulip {

struct Checkpoint {
  NamedTensors model;                 // state dict, reference names, file order
  pickle::Value root;                 // everything else, as inert data
  std::optional<ModelConfig> config;  // from 'tulip_config', else from 'args'
  std::string config_source;          // "tulip_config", "args", "tulip_network" or ""
  std::optional<NetworkSpec> network; // from 'tulip_network' (LiDAR-SR, ILN; TULIP files hold `config`)
  pickle::Value get(const std::string& key) const { return root ? root->get(key) : nullptr; }
};

// Loads {model: state_dict, ...} or a bare state dict (a "module." prefix
// on every key, as DistributedDataParallel writes, is dropped).
Checkpoint read_checkpoint(const std::string& path);

// The architecture in a reference `args` (argparse.Namespace or dict):
// model_select names a preset when it is one; explicit keys (img_size /
// img_size_low_res, target_img_size / img_size_high_res, patch_size,
// window_size, embed_dim, depths, num_heads, flags...) override it.
ModelConfig config_from_args(const pickle::Value& args, const std::string& source);

// Copies `sd` into `net`. One DataError listing every missing, unexpected
// and mis-shaped key (expected vs found shape) when they do not match.
void load_state_dict(NetworkImpl& net, const NamedTensors& sd, const std::string& source);

// As load_state_dict, but each weight of `sd` that is contiguous, on the
// network's device and of its type becomes the network's tensor itself
// (shared storage, no copy); others are copied. For networks that run, not
// train: changing one changes both.
void share_state_dict(NetworkImpl& net, const NamedTensors& sd, const std::string& source);

// Builds the network of a checkpoint: `config_path` (a config.json) when not
// empty, else the checkpoint's own config; eval mode, on `device`.
TulipNet load_tulip(const std::string& checkpoint_path, const std::string& config_path, torch::Device device);
// The architecture of a checkpoint already read: `config_path` (a
// config.json) when not empty, else the checkpoint's own; `source` names it in errors.
ModelConfig checkpoint_config(const Checkpoint& ck, const std::string& source, const std::string& config_path);
// load_tulip from a checkpoint already read (`source` names it in errors);
// cols > 0 builds the network at that width (the weights do not depend on
// it; DataError when the geometry does not allow it). On the CPU the
// network's tensors are ck's own (share_state_dict).
TulipNet tulip_from_checkpoint(const Checkpoint& ck, const std::string& source, const std::string& config_path,
                               torch::Device device, int64_t cols = 0);
// The network of a checkpoint, any kind: `config_path` (a TULIP config.json)
// when not empty, else the checkpoint's own description; DataError naming
// `source` when it has none.
NetworkSpec checkpoint_spec(const Checkpoint& ck, const std::string& source, const std::string& config_path);
// As tulip_from_checkpoint, for any kind.
Network network_from_checkpoint(const Checkpoint& ck, const std::string& source, const std::string& config_path,
                                torch::Device device, int64_t cols = 0);
// The network `spec` describes (e.g. checkpoint_spec's, adjusted) with the
// checkpoint's weights.
Network network_from_checkpoint(const Checkpoint& ck, NetworkSpec spec, const std::string& source,
                                torch::Device device, int64_t cols = 0);
Network load_network(const std::string& checkpoint_path, const std::string& config_path, torch::Device device);

// True when `tulip train` trained it on crops of its data (args.crop): its
// config then holds the crop's width, not the sensor's.
bool trained_on_crops(const Checkpoint& ck);

// {'model': OrderedDict state dict, 'tulip_config': dict, **extra} with
// extra e.g. {"optimizer", ...}, {"epoch", pickle::integer(n)}, {"args", ...};
// other kinds than TULIP write 'tulip_network' ({kind, config}) instead.
void save_checkpoint(const std::string& path, const NetworkImpl& net,
                     const std::vector<std::pair<std::string, pickle::Value>>& extra = {});

// State dict as an OrderedDict value tree, and back.
pickle::Value state_dict_value(const NamedTensors& sd);
NamedTensors state_dict_from_value(const pickle::Value& v, const std::string& source);

}  // namespace tulip
