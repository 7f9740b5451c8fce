#include "model/checkpoint.h"

#include <cstring>
#include <map>
#include <set>
#include <sstream>

#include "util/atomic_file.h"
#include "util/error.h"

namespace tulip {

namespace {

std::string shape_str(c10::IntArrayRef s) {
  std::string out = "[";
  for (size_t i = 0; i < s.size(); ++i) out += (i ? ", " : "") + std::to_string(s[i]);
  return out + "]";
}

// TULIP's relative position index: fixed by the window size, so a
// checkpoint's must equal the network's (other integer buffers are state).
bool is_window_index(const std::string& key) {
  const std::string tail = "relative_position_index";
  return key.size() >= tail.size() && key.compare(key.size() - tail.size(), tail.size(), tail) == 0;
}

}  // namespace

pickle::Value state_dict_value(const NamedTensors& sd) {
  std::vector<std::pair<pickle::Value, pickle::Value>> entries;
  for (auto& [k, t] : sd) entries.emplace_back(pickle::string(k), pickle::tensor(t));
  return pickle::dict(std::move(entries), true);
}

NamedTensors state_dict_from_value(const pickle::Value& v, const std::string& source) {
  if (!v || !v->is(pickle::Kind::dict)) throw file_error(source, "state dict is not a dict");
  NamedTensors out;
  for (auto& [k, t] : v->entries) {
    if (!k->is(pickle::Kind::string)) throw file_error(source, "state dict key is a " + k->describe());
    if (!t->is(pickle::Kind::tensor))
      throw file_error(source, "state dict entry '" + k->s + "' is a " + t->describe() + ", not a tensor");
    out.emplace_back(k->s, t->tensor);
  }
  bool all_prefixed = !out.empty();
  for (auto& e : out) all_prefixed = all_prefixed && e.first.rfind("module.", 0) == 0;
  if (all_prefixed)
    for (auto& e : out) e.first = e.first.substr(7);
  return out;
}

ModelConfig config_from_args(const pickle::Value& args, const std::string& source) {
  const pickle::Node* attrs = args ? args->attributes() : nullptr;
  if (!attrs) throw file_error(source, "checkpoint 'args' is not an argparse.Namespace or dict");
  nlohmann::json j;
  try {
    j = pickle::to_json(pickle::dict(attrs->entries));
  } catch (const DataError&) {
    // Arguments that are not plain data: take only the plain ones.
    j = nlohmann::json::object();
    for (auto& [k, v] : attrs->entries) try {
        if (k->is(pickle::Kind::string)) j[k->s] = pickle::to_json(v);
      } catch (const DataError&) {
      }
  }
  static const std::set<std::string> kKeys = {
      "img_size",  "target_img_size", "patch_size",    "in_chans",      "embed_dim",        "window_size",
      "depths",    "num_heads",       "mlp_ratio",     "qkv_bias",      "drop_rate",        "attn_drop_rate",
      "drop_path_rate", "pixel_shuffle", "circular_padding", "log_transform", "patch_unmerging", "swin_v2",
      "layer_norm_eps"};
  nlohmann::json arch = nlohmann::json::object();
  for (auto& [k, v] : j.items())
    if (kKeys.count(k)) arch[k] = v;
  // The reference's command line names the sizes differently.
  if (j.contains("img_size_low_res")) arch["img_size"] = j["img_size_low_res"];
  if (j.contains("img_size_high_res")) arch["target_img_size"] = j["img_size_high_res"];
  if (arch.contains("window_size") && arch["window_size"].is_number_integer())
    arch["window_size"] = {arch["window_size"], arch["window_size"]};

  ModelConfig base;
  std::string select = j.contains("model_select") && j["model_select"].is_string() ? j["model_select"].get<std::string>() : "";
  if (is_preset(select)) {
    base = preset(select, base.img_size, base.target_img_size);
  } else if (!arch.contains("depths") || !arch.contains("embed_dim")) {
    throw file_error(source, "cannot tell the architecture from args (model_select '" + select +
                                 "' is not a known preset and depths/embed_dim are absent); give a model config");
  }
  nlohmann::json merged = config_to_json(base);
  for (auto& [k, v] : arch.items()) merged[k] = v;
  return config_from_json(merged, source + " (args)");
}

Checkpoint read_checkpoint(const std::string& path) {
  Checkpoint ck;
  ck.root = read_torch_archive(path);
  pickle::Value sd = ck.root;
  if (ck.root->is(pickle::Kind::dict) && ck.root->get("model")) sd = ck.root->get("model");
  else if (ck.root->is(pickle::Kind::dict) && ck.root->get("state_dict")) sd = ck.root->get("state_dict");
  if (!sd->is(pickle::Kind::dict))
    throw file_error(path, "checkpoint holds a " + ck.root->describe() + ", not a state dict or {'model': ...}");
  ck.model = state_dict_from_value(sd, path);
  if (auto tn = ck.get("tulip_network")) {
    ck.network = spec_from_json(pickle::to_json(tn), path + " (tulip_network)");
    ck.config_source = "tulip_network";
    if (ck.network->kind == ModelKind::tulip) ck.config = ck.network->tulip;
    return ck;
  }
  if (auto tc = ck.get("tulip_config")) {
    ck.config = config_from_json(pickle::to_json(tc), path + " (tulip_config)");
    ck.config_source = "tulip_config";
  } else if (auto args = ck.get("args")) {
    ck.config = config_from_args(args, path);
    ck.config_source = "args";
  }
  return ck;
}

namespace {

// `sd` by name, after checking it matches `expected` (the network's own).
std::map<std::string, torch::Tensor> matching_state_dict(const NamedTensors& expected, const NamedTensors& sd,
                                                         const std::string& source) {
  std::map<std::string, torch::Tensor> given;
  for (auto& [k, t] : sd) given[k] = t;
  std::vector<std::string> problems;
  std::set<std::string> known;
  for (auto& [k, t] : expected) {
    known.insert(k);
    auto it = given.find(k);
    if (it == given.end()) {
      problems.push_back("missing " + k + " (expected " + shape_str(t.sizes()) + ")");
    } else if (it->second.sizes() != t.sizes()) {
      problems.push_back("shape of " + k + ": expected " + shape_str(t.sizes()) + ", found " +
                         shape_str(it->second.sizes()));
    } else if (t.is_floating_point() != it->second.is_floating_point()) {
      problems.push_back("dtype of " + k + ": expected " + std::string(c10::toString(t.scalar_type())) + ", found " +
                         c10::toString(it->second.scalar_type()));
    } else if (is_window_index(k) && !torch::equal(t.cpu(), it->second.to(t.scalar_type()))) {
      problems.push_back(k + " differs from the index this window size gives");
    }
  }
  for (auto& [k, t] : sd)
    if (!known.count(k)) problems.push_back("unexpected " + k + " (found " + shape_str(t.sizes()) + ")");
  if (!problems.empty()) {
    std::string msg = "state dict does not match the network (" + std::to_string(problems.size()) + " problems):";
    for (auto& p : problems) msg += "\n  " + p;
    throw file_error(source, msg);
  }
  return given;
}

}  // namespace

void load_state_dict(NetworkImpl& net, const NamedTensors& sd, const std::string& source) {
  NamedTensors expected = net.state_dict();
  auto given = matching_state_dict(expected, sd, source);
  torch::NoGradGuard no_grad;
  for (auto& [k, t] : expected) t.copy_(given[k]);
}

void share_state_dict(NetworkImpl& net, const NamedTensors& sd, const std::string& source) {
  NamedTensors expected = net.state_dict();
  auto given = matching_state_dict(expected, sd, source);
  torch::NoGradGuard no_grad;
  for (auto& [k, t] : expected) {
    const torch::Tensor& g = given[k];
    if (g.device() == t.device() && g.scalar_type() == t.scalar_type() && g.is_contiguous())
      t.set_data(g);
    else
      t.copy_(g);
  }
}

ModelConfig checkpoint_config(const Checkpoint& ck, const std::string& source, const std::string& config_path) {
  if (!config_path.empty()) return load_config(config_path);
  if (ck.config) return *ck.config;
  if (ck.network) throw file_error(source, "holds a " + ck.network->name() + " network; this needs a TULIP one");
  throw file_error(source, "checkpoint has neither tulip_config nor args; give a model config");
}

TulipNet tulip_from_checkpoint(const Checkpoint& ck, const std::string& source, const std::string& config_path,
                               torch::Device device, int64_t cols) {
  // checkpoint_config says what the file holds when it is not TULIP.
  Network net = network_from_checkpoint(ck, checkpoint_config(ck, source, config_path), source, device, cols);
  return TulipNet(std::dynamic_pointer_cast<TulipNetImpl>(net.ptr()));
}

TulipNet load_tulip(const std::string& checkpoint_path, const std::string& config_path, torch::Device device) {
  return tulip_from_checkpoint(read_checkpoint(checkpoint_path), checkpoint_path, config_path, device);
}

NetworkSpec checkpoint_spec(const Checkpoint& ck, const std::string& source, const std::string& config_path) {
  if (!config_path.empty()) return load_config(config_path);
  if (ck.network) return *ck.network;
  return checkpoint_config(ck, source, config_path);
}

Network network_from_checkpoint(const Checkpoint& ck, const std::string& source, const std::string& config_path,
                                torch::Device device, int64_t cols) {
  return network_from_checkpoint(ck, checkpoint_spec(ck, source, config_path), source, device, cols);
}

Network network_from_checkpoint(const Checkpoint& ck, NetworkSpec spec, const std::string& source,
                                torch::Device device, int64_t cols) {
  if (cols > 0) {
    spec.set_sizes({spec.low()[0], cols}, {spec.high()[0], cols});
    try {
      spec.validate();
    } catch (const UsageError& e) {
      throw file_error(source, "the network cannot run at " + std::to_string(cols) + " columns: " + e.what());
    }
  }
  Network net = [&] {
    const SkipWeightInit skip;  // share_state_dict sets every weight
    return build_network(spec);
  }();
  share_state_dict(*net, ck.model, source);
  net->to(device);
  net->eval();
  return net;
}

Network load_network(const std::string& checkpoint_path, const std::string& config_path, torch::Device device) {
  return network_from_checkpoint(read_checkpoint(checkpoint_path), checkpoint_path, config_path, device);
}

bool trained_on_crops(const Checkpoint& ck) {
  const pickle::Value args = ck.get("args");
  const pickle::Node* attrs = args ? args->attributes() : nullptr;
  const pickle::Value crop = attrs ? attrs->get("crop") : nullptr;
  return crop && crop->is(pickle::Kind::boolean) && crop->b;
}

void save_checkpoint(const std::string& path, const NetworkImpl& net,
                     const std::vector<std::pair<std::string, pickle::Value>>& extra) {
  std::vector<std::pair<pickle::Value, pickle::Value>> entries;
  entries.emplace_back(pickle::string("model"), state_dict_value(net.state_dict()));
  for (auto& [k, v] : extra) entries.emplace_back(pickle::string(k), v);
  const NetworkSpec spec = spec_of(net);
  if (spec.kind == ModelKind::tulip)
    entries.emplace_back(pickle::string("tulip_config"), pickle::from_json(config_to_json(spec.tulip)));
  else
    entries.emplace_back(pickle::string("tulip_network"), pickle::from_json(spec_to_json(spec)));
  write_torch_archive(path, pickle::dict(std::move(entries)));
}

}  // namespace tulip
