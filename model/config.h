// Architecture of a TULIP network: the constructor arguments of the
// reference (keys of fixtures/parity/*/config.json), presets, and the size
// rules every configuration must satisfy.
#pragma once
#include <array>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace tulip {

using Size2 = std::array<int64_t, 2>;  // (height, width)
// "16x1024".
std::string size_text(Size2 s);

struct ModelConfig {
  Size2 img_size{16, 1024};         // low-resolution input H x W
  Size2 target_img_size{64, 1024};  // output H x W
  Size2 patch_size{1, 4};
  int64_t in_chans = 1;
  int64_t embed_dim = 96;
  Size2 window_size{2, 8};
  std::vector<int64_t> depths{2, 2, 2, 2};
  std::vector<int64_t> num_heads{3, 6, 12, 24};
  double mlp_ratio = 4.0;
  bool qkv_bias = true;
  double drop_rate = 0.0;
  double attn_drop_rate = 0.0;
  double drop_path_rate = 0.1;
  bool pixel_shuffle = true;
  bool circular_padding = true;
  bool log_transform = true;
  bool patch_unmerging = true;
  bool swin_v2 = false;  // only false is implemented (the reference runs)
  double layer_norm_eps = 1e-6;

  int64_t num_stages() const { return static_cast<int64_t>(depths.size()); }
  int64_t stage_dim(int64_t i) const { return embed_dim << i; }
  // Token grid of encoder stage i (stage 0 = after patch embedding).
  Size2 stage_resolution(int64_t i) const;
  // Window and shift a block of stage i uses: (Mh, Mw) normally, the
  // narrow-stage fallback (1, Mh*Mw) with shift (0, Mh*Mw/2) when H_i < Mh.
  Size2 stage_window(int64_t i) const;
  Size2 stage_shift(int64_t i) const;
  // Head upsampling factors (rh, rw): target size / stage-0 token grid.
  Size2 head_factors() const;
  int64_t mlp_hidden(int64_t dim) const { return static_cast<int64_t>(static_cast<double>(dim) * mlp_ratio); }

  // Throws UsageError naming the broken rule and, for image sizes, the
  // nearest sizes that work.
  void validate() const;
  bool operator==(const ModelConfig& o) const;
};

// The first rule `cfg` breaks, or "" when it is valid.
std::string config_problem(const ModelConfig& cfg);

nlohmann::json config_to_json(const ModelConfig& cfg);
// Unknown keys are an error (typos would silently change the model); the
// fixture's bookkeeping keys (seed, loss, pixel_loss, state_dict) are ignored.
ModelConfig config_from_json(const nlohmann::json& j, const std::string& source);
ModelConfig load_config(const std::string& path);  // DataError naming the file

// Presets at a given low -> high resolution: tulip_base, tulip_large and the
// Table 4 ablations swin_unet, model1, model2, model3, model4.
ModelConfig preset(const std::string& name, Size2 low, Size2 high);
std::vector<std::string> preset_names();
std::string preset_description(const std::string& name);
bool is_preset(const std::string& name);

}  // namespace tulip
