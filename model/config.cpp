#include "model/config.h"

#include <fstream>
#include <sstream>

#include "util/config_file.h"
#include "util/error.h"

namespace tulip {

std::string size_text(Size2 s) { return std::to_string(s[0]) + "x" + std::to_string(s[1]); }

Size2 ModelConfig::stage_resolution(int64_t i) const {
  return {img_size[0] / patch_size[0] >> i, img_size[1] / patch_size[1] >> i};
}

Size2 ModelConfig::stage_window(int64_t i) const {
  if (stage_resolution(i)[0] < window_size[0]) return {1, window_size[0] * window_size[1]};
  return window_size;
}

Size2 ModelConfig::stage_shift(int64_t i) const {
  Size2 w = stage_window(i);
  return {w[0] / 2, w[1] / 2};
}

Size2 ModelConfig::head_factors() const {
  Size2 r0 = stage_resolution(0);
  return {target_img_size[0] / r0[0], target_img_size[1] / r0[1]};
}

bool ModelConfig::operator==(const ModelConfig& o) const { return config_to_json(*this) == config_to_json(o); }

namespace {


// Which image-size field a problem is about, so validate() can search it.
enum class Field { none, img_h, img_w, target_h, target_w };

// What is wrong with the stages, widths and rates, "" when nothing.
std::string layer_problem(const ModelConfig& c) {
  if (c.swin_v2) return "swin_v2 = true is not supported (the reference runs use Swin v1 blocks)";
  if (c.in_chans < 1) return "in_chans must be >= 1";
  if (c.embed_dim < 1) return "embed_dim must be >= 1";
  if (c.depths.empty()) return "depths must name at least one stage";
  if (c.depths.size() != c.num_heads.size())
    return "depths and num_heads must have the same length (" + std::to_string(c.depths.size()) + " vs " +
           std::to_string(c.num_heads.size()) + ")";
  if (c.depths.size() > 12) return "at most 12 stages";
  for (size_t i = 0; i < c.depths.size(); ++i) {
    if (c.depths[i] < 1) return "depths[" + std::to_string(i) + "] must be >= 1";
    if (c.num_heads[i] < 1) return "num_heads[" + std::to_string(i) + "] must be >= 1";
    int64_t d = c.stage_dim(static_cast<int64_t>(i));
    if (d % c.num_heads[i] != 0)
      return "stage " + std::to_string(i) + " width embed_dim*2^" + std::to_string(i) + " = " +
             std::to_string(d) + " must be divisible by num_heads[" + std::to_string(i) +
             "] = " + std::to_string(c.num_heads[i]);
  }
  if (c.patch_size[0] < 1 || c.patch_size[1] < 1) return "patch_size must be positive";
  if (c.window_size[0] < 1 || c.window_size[1] < 1) return "window_size must be positive";
  if (c.circular_padding && c.patch_size[1] % 2 != 0)
    return "circular_padding pads patch width/2 on each side: patch width " +
           std::to_string(c.patch_size[1]) + " must be even";
  if (!(c.mlp_ratio > 0) || c.mlp_hidden(c.embed_dim) < 1) return "mlp_ratio must be > 0";
  for (double p : {c.drop_rate, c.attn_drop_rate, c.drop_path_rate})
    if (!(p >= 0 && p < 1)) return "dropout and drop-path rates must lie in [0, 1)";
  if (!(c.layer_norm_eps > 0)) return "layer_norm_eps must be > 0";
  return "";
}

// What is wrong with the image sizes, and which field it is about.
std::string size_problem(const ModelConfig& c, Field* field) {
  auto fail = [&](Field f, const std::string& msg) {
    if (field) *field = f;
    return msg;
  };
  for (int a = 0; a < 2; ++a) {
    Field f = a == 0 ? Field::img_h : Field::img_w;
    const char* axis = a == 0 ? "height" : "width";
    if (c.img_size[a] < 1) return fail(f, std::string("img_size ") + axis + " must be positive");
    if (c.img_size[a] % c.patch_size[a] != 0)
      return fail(f, std::string("img_size ") + axis + " " + std::to_string(c.img_size[a]) +
                         " must be a multiple of the patch " + axis + " " + std::to_string(c.patch_size[a]));
    int64_t n0 = c.img_size[a] / c.patch_size[a];
    int64_t halvings = c.num_stages() - 1;
    if (n0 % (int64_t{1} << halvings) != 0)
      return fail(f, std::string("img_size ") + axis + " / patch " + axis + " = " + std::to_string(n0) +
                         " must be divisible by 2^" + std::to_string(halvings) + " (patch merging halves it " +
                         std::to_string(halvings) + " times for " + std::to_string(c.num_stages()) + " stages)");
  }
  for (int64_t i = 0; i < c.num_stages(); ++i) {
    Size2 r = c.stage_resolution(i), w = c.stage_window(i);
    if (r[0] % w[0] != 0 || r[1] % w[1] != 0) {
      bool narrow = w != c.window_size;
      Field f = r[1] % w[1] != 0 ? Field::img_w : Field::img_h;
      return fail(f, "stage " + std::to_string(i) + " token grid " + size_text(r) + " must be divisible by its window " +
                         size_text(w) +
                         (narrow ? " (stages lower than the window height use window 1 x Mh*Mw)" : ""));
    }
  }
  Size2 r0 = c.stage_resolution(0);
  for (int a = 0; a < 2; ++a) {
    Field f = a == 0 ? Field::target_h : Field::target_w;
    const char* axis = a == 0 ? "height" : "width";
    if (c.target_img_size[a] < 1 || c.target_img_size[a] % r0[a] != 0)
      return fail(f, std::string("target_img_size ") + axis + " " + std::to_string(c.target_img_size[a]) +
                         " must be a positive multiple of the stage-0 token " + axis + " " + std::to_string(r0[a]) +
                         " (img_size / patch_size), the head upsamples by an integer factor");
  }
  return "";
}

std::string problem(const ModelConfig& c, Field* field) {
  if (field) *field = Field::none;
  const std::string layers = layer_problem(c);
  return layers.empty() ? size_problem(c, field) : layers;
}

int64_t& field_ref(ModelConfig& c, Field f) {
  switch (f) {
    case Field::img_h: return c.img_size[0];
    case Field::img_w: return c.img_size[1];
    case Field::target_h: return c.target_img_size[0];
    default: return c.target_img_size[1];
  }
}

const char* field_name(Field f) {
  switch (f) {
    case Field::img_h: return "img_size height";
    case Field::img_w: return "img_size width";
    case Field::target_h: return "target_img_size height";
    default: return "target_img_size width";
  }
}

}  // namespace

std::string config_problem(const ModelConfig& cfg) { return problem(cfg, nullptr); }

void ModelConfig::validate() const {
  Field f = Field::none;
  std::string msg = problem(*this, &f);
  if (msg.empty()) return;
  if (f != Field::none) {
    // Search the offending size alone for the closest values that work.
    ModelConfig c = *this;
    int64_t v = field_ref(c, f);
    // An input size drags the target along when the target is a multiple of
    // it (the usual 16x1024 -> 64x1024): only the pair can change.
    const int axis = f == Field::img_h ? 0 : f == Field::img_w ? 1 : -1;
    const int64_t ratio = axis >= 0 && target_img_size[axis] % img_size[axis] == 0
                              ? target_img_size[axis] / img_size[axis] : 0;
    auto works = [&](int64_t x) {
      field_ref(c, f) = x;
      if (ratio) c.target_img_size[axis] = x * ratio;
      return problem(c, nullptr).empty();
    };
    int64_t below = 0, above = 0;
    for (int64_t d = 1; d <= 65536 && (!below || !above); ++d) {
      if (!below && v - d >= 1 && works(v - d)) below = v - d;
      if (!above && works(v + d)) above = v + d;
    }
    std::ostringstream s;
    if (below || above) {
      s << "; nearest " << field_name(f) << " that works:";
      if (below) s << " " << below;
      if (below && above) s << " or";
      if (above) s << " " << above;
    }
    msg += s.str();
  }
  throw UsageError("invalid TULIP configuration (" + size_text(img_size) + " -> " + size_text(target_img_size) +
                   "): " + msg);
}

nlohmann::json config_to_json(const ModelConfig& c) {
  return {{"img_size", c.img_size},
          {"target_img_size", c.target_img_size},
          {"patch_size", c.patch_size},
          {"in_chans", c.in_chans},
          {"embed_dim", c.embed_dim},
          {"window_size", c.window_size},
          {"depths", c.depths},
          {"num_heads", c.num_heads},
          {"mlp_ratio", c.mlp_ratio},
          {"qkv_bias", c.qkv_bias},
          {"drop_rate", c.drop_rate},
          {"attn_drop_rate", c.attn_drop_rate},
          {"drop_path_rate", c.drop_path_rate},
          {"pixel_shuffle", c.pixel_shuffle},
          {"circular_padding", c.circular_padding},
          {"log_transform", c.log_transform},
          {"patch_unmerging", c.patch_unmerging},
          {"swin_v2", c.swin_v2},
          {"layer_norm_eps", c.layer_norm_eps}};
}

ModelConfig config_from_json(const nlohmann::json& j, const std::string& source) {
  if (!j.is_object()) throw file_error(source, "model config must be a JSON object");
  ModelConfig c;
  auto size2 = [&](const nlohmann::json& v, const std::string& key) {
    if (!v.is_array() || v.size() != 2 || !v[0].is_number_integer() || !v[1].is_number_integer())
      throw file_error(source, "'" + key + "' must be a list of two integers");
    return Size2{v[0].get<int64_t>(), v[1].get<int64_t>()};
  };
  auto ints = [&](const nlohmann::json& v, const std::string& key) {
    if (!v.is_array()) throw file_error(source, "'" + key + "' must be a list of integers");
    std::vector<int64_t> out;
    for (auto& e : v) {
      if (!e.is_number_integer()) throw file_error(source, "'" + key + "' must be a list of integers");
      out.push_back(e.get<int64_t>());
    }
    return out;
  };
  auto num = [&](const nlohmann::json& v, const std::string& key) {
    if (!v.is_number()) throw file_error(source, "'" + key + "' must be a number");
    return v.get<double>();
  };
  auto integer = [&](const nlohmann::json& v, const std::string& key) {
    if (!v.is_number_integer()) throw file_error(source, "'" + key + "' must be an integer");
    return v.get<int64_t>();
  };
  auto flag = [&](const nlohmann::json& v, const std::string& key) {
    if (!v.is_boolean()) throw file_error(source, "'" + key + "' must be true or false");
    return v.get<bool>();
  };
  for (auto& [key, v] : j.items()) {
    if (key == "img_size") c.img_size = size2(v, key);
    else if (key == "target_img_size") c.target_img_size = size2(v, key);
    else if (key == "patch_size") c.patch_size = size2(v, key);
    else if (key == "window_size") c.window_size = size2(v, key);
    else if (key == "in_chans") c.in_chans = integer(v, key);
    else if (key == "embed_dim") c.embed_dim = integer(v, key);
    else if (key == "depths") c.depths = ints(v, key);
    else if (key == "num_heads") c.num_heads = ints(v, key);
    else if (key == "mlp_ratio") c.mlp_ratio = num(v, key);
    else if (key == "drop_rate") c.drop_rate = num(v, key);
    else if (key == "attn_drop_rate") c.attn_drop_rate = num(v, key);
    else if (key == "drop_path_rate") c.drop_path_rate = num(v, key);
    else if (key == "layer_norm_eps") c.layer_norm_eps = num(v, key);
    else if (key == "qkv_bias") c.qkv_bias = flag(v, key);
    else if (key == "pixel_shuffle") c.pixel_shuffle = flag(v, key);
    else if (key == "circular_padding") c.circular_padding = flag(v, key);
    else if (key == "log_transform") c.log_transform = flag(v, key);
    else if (key == "patch_unmerging") c.patch_unmerging = flag(v, key);
    else if (key == "swin_v2") c.swin_v2 = flag(v, key);
    else if (key == "seed" || key == "loss" || key == "pixel_loss" || key == "state_dict") continue;
    else throw file_error(source, "unknown model config key '" + key + "'");
  }
  if (c.swin_v2) throw file_error(source, "swin_v2 = true is not supported (only Swin v1 blocks are implemented)");
  return c;
}

ModelConfig load_config(const std::string& path) { return config_from_json(read_config_file(path), path); }

namespace {

struct Preset {
  const char* name;
  const char* description;
};

const Preset kPresets[] = {
    {"tulip_base", "TULIP: C=96, depths 2,2,2,2, heads 3,6,12,24, patch 1x4, window 2x8, CP/PU/PS"},
    {"tulip_large", "TULIP-L: C=96, depths 2,2,2,2,2, heads 3,6,12,24,48, patch 1x4, window 2x8, CP/PU/PS"},
    {"swin_unet",
     "Table 4 baseline (Swin-Unet): patch 4x4, square window 4x4, no CP/PU/PS. A 4x4 patch leaves 4 token rows "
     "at 16x1024, too few for four stages, so this variant has three stages (depths 2,2,2, heads 3,6,12); the head "
     "upsamples by (16, 4) to reach the target"},
    {"model1", "Table 4 Model 1: patch 2x2, square window 4x4, no CP/PU/PS, four stages"},
    {"model2", "Table 4 Model 2: patch 1x4, square window 4x4, no CP/PU/PS"},
    {"model3", "Table 4 Model 3: patch 1x4, rectangular window 2x8, no CP/PU/PS"},
    {"model4", "Table 4 Model 4: patch 1x4, window 2x8, CP/PU/PS (= tulip_base; TULIP adds MC dropout at inference)"},
};

}  // namespace

std::vector<std::string> preset_names() {
  std::vector<std::string> out;
  for (auto& p : kPresets) out.push_back(p.name);
  return out;
}

bool is_preset(const std::string& name) {
  for (auto& p : kPresets)
    if (name == p.name) return true;
  return false;
}

std::string preset_description(const std::string& name) {
  for (auto& p : kPresets)
    if (name == p.name) return p.description;
  throw UsageError("unknown preset '" + name + "'");
}

ModelConfig preset(const std::string& name, Size2 low, Size2 high) {
  if (!is_preset(name)) {
    std::string all;
    for (auto& n : preset_names()) all += (all.empty() ? "" : ", ") + n;
    throw UsageError("unknown preset '" + name + "' (known: " + all + ")");
  }
  ModelConfig c;  // defaults are tulip_base
  c.img_size = low;
  c.target_img_size = high;
  auto plain = [&](Size2 patch, Size2 window) {
    c.patch_size = patch;
    c.window_size = window;
    c.circular_padding = c.patch_unmerging = c.pixel_shuffle = false;
  };
  if (name == "tulip_large") {
    c.depths = {2, 2, 2, 2, 2};
    c.num_heads = {3, 6, 12, 24, 48};
  } else if (name == "swin_unet") {
    plain({4, 4}, {4, 4});
    c.depths = {2, 2, 2};
    c.num_heads = {3, 6, 12};
  } else if (name == "model1") {
    plain({2, 2}, {4, 4});
  } else if (name == "model2") {
    plain({1, 4}, {4, 4});
  } else if (name == "model3") {
    plain({1, 4}, {2, 8});
  }
  return c;
}

}  // namespace tulip
