#include "model/checkpoint.h"

#include <caffe2/serialize/inline_container.h>
#include <caffe2/serialize/read_adapter_interface.h>
#include <zlib.h>

#include <cstring>
#include <map>
#include <set>
#include <sstream>

#include "util/atomic_file.h"
#include "util/error.h"

namespace tulip {

namespace {

// miniz asks for ranges from a corrupt directory too: never read past the end.
class BoundedAdapter final : public caffe2::serialize::ReadAdapterInterface {
 public:
  explicit BoundedAdapter(const std::string& bytes) : bytes_(bytes) {}
  size_t size() const override { return bytes_.size(); }
  size_t read(uint64_t pos, void* buf, size_t n, const char* = "") const override {
    if (pos >= bytes_.size()) return 0;
    size_t k = std::min<uint64_t>(n, bytes_.size() - pos);
    std::memcpy(buf, bytes_.data() + pos, k);
    return k;
  }

 private:
  const std::string& bytes_;
};

std::string shape_str(c10::IntArrayRef s) {
  std::string out = "[";
  for (size_t i = 0; i < s.size(); ++i) out += (i ? ", " : "") + std::to_string(s[i]);
  return out + "]";
}

template <class F>
auto archive_call(const std::string& name, const char* what, F&& f) -> decltype(f()) {
  try {
    return f();
  } catch (const DataError&) {
    throw;
  } catch (const c10::Error& e) {
    throw file_error(name, std::string(what) + ": " + e.what_without_backtrace());
  } catch (const std::exception& e) {
    throw file_error(name, std::string(what) + ": " + e.what());
  }
}

// CRC-32 of every record, from the zip central directory. LibTorch builds
// miniz without its CRC checks, so a flipped byte in a tensor would
// otherwise load silently. Keys drop the archive's top folder ("x/data/0" -> "data/0").
std::map<std::string, uint32_t> record_crcs(const std::string& b, const std::string& name) {
  auto u16 = [&](size_t p) { return uint32_t(uint8_t(b[p])) | uint32_t(uint8_t(b[p + 1])) << 8; };
  auto u32 = [&](size_t p) { return u16(p) | u16(p + 2) << 16; };
  const char* bad = "corrupt or truncated checkpoint archive: bad zip central directory";
  size_t eocd = std::string::npos;
  for (size_t p = b.size() >= 22 ? b.size() - 22 : 0;; --p) {
    if (u32(p) == 0x06054b50u) {
      eocd = p;
      break;
    }
    if (p == 0 || b.size() - p > 22 + 65535) break;
  }
  if (eocd == std::string::npos) throw file_error(name, bad);
  uint64_t count = u16(eocd + 10), off = u32(eocd + 16);
  if (count == 0xffff || off == 0xffffffffu) {  // zip64: its own end record
    if (eocd < 20 || u32(eocd - 20) != 0x07064b50u) throw file_error(name, bad);
    uint64_t z = u32(eocd - 12) | uint64_t(u32(eocd - 8)) << 32;
    if (z + 56 > b.size() || u32(z) != 0x06064b50u) throw file_error(name, bad);
    count = u32(z + 32) | uint64_t(u32(z + 36)) << 32;
    off = u32(z + 48) | uint64_t(u32(z + 52)) << 32;
  }
  std::map<std::string, uint32_t> crcs;
  size_t p = off;
  for (uint64_t i = 0; i < count; ++i) {
    if (p + 46 > b.size() || u32(p) != 0x02014b50u) throw file_error(name, bad);
    const size_t n = u16(p + 28), extra = u16(p + 30), comment = u16(p + 32);
    if (p + 46 + n > b.size()) throw file_error(name, bad);
    std::string rec = b.substr(p + 46, n);
    auto slash = rec.find('/');
    crcs[slash == std::string::npos ? rec : rec.substr(slash + 1)] = u32(p + 16);
    p += 46 + n + extra + comment;
  }
  return crcs;
}

void check_crc(const std::map<std::string, uint32_t>& crcs, const std::string& record, const void* data, size_t n,
               const std::string& name) {
  auto it = crcs.find(record);
  if (it == crcs.end()) throw file_error(name, "record " + record + " is not in the zip directory");
  uLong c = crc32(0L, Z_NULL, 0);
  const auto* bytes = static_cast<const Bytef*>(data);
  for (size_t done = 0; done < n;) {  // crc32 takes uInt lengths
    const uInt step = static_cast<uInt>(std::min<size_t>(n - done, 1u << 30));
    c = crc32(c, bytes + done, step);
    done += step;
  }
  if (uint32_t(c) != it->second) throw file_error(name, "record " + record + " fails its CRC-32 check (corrupt file)");
}

}  // namespace

pickle::Value parse_torch_archive(const std::string& bytes, const std::string& name) {
  if (bytes.size() >= 2 && static_cast<uint8_t>(bytes[0]) == 0x80 && bytes.size() < 4 + 2)
    throw file_error(name, "truncated file");
  if (bytes.size() >= 2 && static_cast<uint8_t>(bytes[0]) == 0x80)
    throw file_error(name, "legacy (pre-1.6, non-zip) torch.save format is not supported; re-save it with a newer PyTorch");
  if (bytes.size() < 22 || bytes.compare(0, 2, "PK") != 0)
    throw file_error(name, "not a torch.save zip archive (no zip signature)");
  const char* corrupt = "corrupt or truncated checkpoint archive";
  auto reader = archive_call(name, corrupt, [&] {
    return std::make_unique<caffe2::serialize::PyTorchStreamReader>(std::make_shared<BoundedAdapter>(bytes));
  });
  if (!archive_call(name, corrupt, [&] { return reader->hasRecord("data.pkl"); }))
    throw file_error(name, "archive has no data.pkl (is this a torch.save file?)");
  const auto crcs = record_crcs(bytes, name);
  auto [pkl_ptr, pkl_size] = archive_call(name, corrupt, [&] { return reader->getRecord("data.pkl"); });
  check_crc(crcs, "data.pkl", pkl_ptr.get(), pkl_size, name);
  std::string pkl(static_cast<const char*>(pkl_ptr.get()), pkl_size);
  auto load = [&](const std::string& key, torch::ScalarType dtype, int64_t numel) {
    if (key.empty() || key.find('/') != std::string::npos || key.find("..") != std::string::npos)
      throw file_error(name, "bad storage key '" + key + "'");
    std::string record = "data/" + key;
    if (!archive_call(name, corrupt, [&] { return reader->hasRecord(record); }))
      throw file_error(name, "missing storage record " + record);
    auto [ptr, size] = archive_call(name, corrupt, [&] { return reader->getRecord(record); });
    check_crc(crcs, record, ptr.get(), size, name);
    size_t want = static_cast<size_t>(numel) * c10::elementSize(dtype);
    if (size != want)
      throw file_error(name, "storage " + record + " has " + std::to_string(size) + " bytes, the pickle says " +
                                 std::to_string(want));
    auto t = torch::empty({numel}, torch::TensorOptions().dtype(dtype));
    if (size) std::memcpy(t.data_ptr(), ptr.get(), size);
    return t;
  };
  return pickle::parse(pkl, load, name);
}

pickle::Value read_torch_archive(const std::string& path) { return parse_torch_archive(read_file(path), path); }

std::string encode_torch_archive(const pickle::Value& root, const std::string& archive_name) {
  std::vector<std::pair<std::string, torch::Tensor>> storages;
  std::string pkl = pickle::write(root, storages);
  std::string out;
  {
    caffe2::serialize::PyTorchStreamWriter writer([&](const void* data, size_t n) {
      out.append(static_cast<const char*>(data), n);
      return n;
    });
    (void)archive_name;  // the writer names the folder "archive" when writing to a function
    writer.writeRecord("data.pkl", pkl.data(), pkl.size());
    writer.writeRecord("byteorder", "little", 6);
    for (auto& [key, t] : storages)
      writer.writeRecord("data/" + key, t.data_ptr(), static_cast<size_t>(t.numel()) * t.element_size());
    writer.writeEndOfFile();
  }
  return out;
}

void write_torch_archive(const std::string& path, const pickle::Value& root) {
  std::string bytes;
  try {
    bytes = encode_torch_archive(root);
  } catch (const c10::Error& e) {
    throw file_error(path, std::string("cannot encode checkpoint: ") + e.what_without_backtrace());
  }
  write_atomic(path, bytes);
}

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
                                 "' is not a known preset and depths/embed_dim are absent); pass --config");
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
  if (auto tc = ck.get("tulip_config")) {
    ck.config = config_from_json(pickle::to_json(tc), path + " (tulip_config)");
    ck.config_source = "tulip_config";
  } else if (auto args = ck.get("args")) {
    ck.config = config_from_args(args, path);
    ck.config_source = "args";
  }
  return ck;
}

void load_state_dict(TulipNetImpl& net, const NamedTensors& sd, const std::string& source) {
  NamedTensors expected = net.state_dict();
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
    } else if (!t.is_floating_point() && !torch::equal(t.cpu(), it->second.to(t.scalar_type()))) {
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
  torch::NoGradGuard no_grad;
  for (auto& [k, t] : expected) t.copy_(given[k]);
}

TulipNet load_tulip(const std::string& checkpoint_path, const std::string& config_path, torch::Device device) {
  Checkpoint ck = read_checkpoint(checkpoint_path);
  ModelConfig cfg;
  if (!config_path.empty()) cfg = load_config(config_path);
  else if (ck.config) cfg = *ck.config;
  else throw file_error(checkpoint_path, "checkpoint has neither tulip_config nor args; pass --config");
  TulipNet net(cfg);
  load_state_dict(*net, ck.model, checkpoint_path);
  net->to(device);
  net->eval();
  return net;
}

void save_checkpoint(const std::string& path, const TulipNetImpl& net,
                     const std::vector<std::pair<std::string, pickle::Value>>& extra) {
  std::vector<std::pair<pickle::Value, pickle::Value>> entries;
  entries.emplace_back(pickle::string("model"), state_dict_value(net.state_dict()));
  for (auto& [k, v] : extra) entries.emplace_back(pickle::string(k), v);
  entries.emplace_back(pickle::string("tulip_config"), pickle::from_json(config_to_json(net.config())));
  write_torch_archive(path, pickle::dict(std::move(entries)));
}

}  // namespace tulip
