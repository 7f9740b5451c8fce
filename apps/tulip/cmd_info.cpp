// tulip info: architecture, per-stage shapes, parameter and multiply-add counts.
#include <iomanip>
#include <iostream>
#include <sstream>

#include "apps/tulip/command.h"
#include "apps/tulip/shared_options.h"
#include "model/checkpoint.h"
#include "model/networks.h"
#include "model/summary.h"
#include "util/error.h"

namespace cmd_info {  // named per file: the CLI is a unity build

struct Options {
  std::string checkpoint, config, preset;
  std::vector<int64_t> low, high;
};

std::string grouped(int64_t n) {
  std::string s = std::to_string(n), out;
  for (size_t i = 0; i < s.size(); ++i) {
    if (i && (s.size() - i) % 3 == 0) out += ',';
    out += s[i];
  }
  return out;
}

// LiDAR-SR and ILN: their kind, sizes, configuration and parameters.
int baseline_info(const std::string& path, const tulip::Network& net) {
  const tulip::NetworkSpec spec = tulip::spec_of(*net);
  std::cout << "model: " << path << " (" << spec.name() << ")\n"
            << "input 1 x " << tulip::size_text(spec.low()) << " -> output 1 x " << tulip::size_text(spec.high()) << "\n"
            << "config: " << tulip::spec_to_json(spec)["config"].dump() << "\n"
            << "parameters: " << grouped(net->parameter_count()) << "\n";
  return 0;
}

int run(const Options& o) {
  tulip::ModelConfig cfg;
  std::string source;
  int64_t params = 0;
  if (!o.checkpoint.empty()) {
    if (!o.preset.empty()) throw tulip::UsageError("give either --checkpoint or --preset, not both");
    tulip::Network any = tulip::load_network(o.checkpoint, o.config, torch::kCPU);
    auto net = std::dynamic_pointer_cast<tulip::TulipNetImpl>(any.ptr());
    if (!net) return baseline_info(o.checkpoint, any);
    cfg = net->config();
    params = net->parameter_count();
    source = o.checkpoint + (o.config.empty() ? "" : " with " + o.config);
  } else {
    if (o.preset.empty()) throw tulip::UsageError("give --checkpoint CK or --preset NAME --low H W --high H W");
    if (o.low.size() != 2 || o.high.size() != 2) throw tulip::UsageError("--preset needs --low H W and --high H W");
    if (!o.config.empty()) throw tulip::UsageError("--config goes with --checkpoint");
    cfg = tulip::preset(o.preset, {o.low[0], o.low[1]}, {o.high[0], o.high[1]});
    params = tulip::TulipNet(cfg)->parameter_count();
    source = "preset " + o.preset + " (" + tulip::preset_description(o.preset) + ")";
  }
  tulip::ArchSummary s = tulip::summarize(cfg);
  tulip::Size2 r = cfg.head_factors();
  std::ostringstream out;
  out << "model: " << source << "\n"
      << "input " << cfg.in_chans << " x " << tulip::size_text(cfg.img_size) << " -> output 1 x " << tulip::size_text(cfg.target_img_size)
      << "\n"
      << "patch " << tulip::size_text(cfg.patch_size) << (cfg.circular_padding ? " (circular padding)" : "") << ", window "
      << tulip::size_text(cfg.window_size) << ", embed_dim " << cfg.embed_dim << ", mlp_ratio " << cfg.mlp_ratio
      << ", patch " << (cfg.patch_unmerging ? "unmerging" : "expanding") << ", head "
      << (cfg.pixel_shuffle ? "pixel shuffle " : "patch expanding ") << r[0] << "x" << r[1]
      << ", log_transform " << (cfg.log_transform ? "on" : "off") << "\n"
      << "config: " << tulip::config_to_json(cfg).dump() << "\n\n"
      << std::left << std::setw(22) << "stage" << std::setw(10) << "tokens" << std::setw(6) << "dim" << std::setw(7)
      << "heads" << std::setw(7) << "depth" << std::setw(9) << "window" << std::setw(8) << "shift"
      << "multiply-adds\n";
  out << std::setw(22) << "patch_embed" << std::setw(10) << tulip::size_text(cfg.stage_resolution(0)) << std::setw(6)
      << cfg.embed_dim << std::setw(37) << "" << grouped(s.embed_macs) << "\n";
  for (auto& st : s.stages)
    out << std::setw(22) << st.name << std::setw(10) << tulip::size_text(st.grid) << std::setw(6) << st.dim << std::setw(7)
        << st.heads << std::setw(7) << st.depth << std::setw(9) << tulip::size_text(st.window) << std::setw(8)
        << tulip::size_text(st.shift) << grouped(st.macs) << "\n";
  out << std::setw(22) << "head + decoder_pred" << std::setw(10) << tulip::size_text(cfg.target_img_size) << std::setw(6)
      << cfg.embed_dim << std::setw(37) << "" << grouped(s.head_macs) << "\n\n"
      << "parameters: " << grouped(params) << "\n"
      << "multiply-adds per image: " << grouped(s.macs) << " (" << std::fixed << std::setprecision(2)
      << static_cast<double>(s.macs) / 1e9 << " G)\n";
  std::cout << out.str();
  return 0;
}

std::string presets_help() {
  std::string h = "Presets (--preset):\n";
  for (auto& n : tulip::preset_names()) h += "  " + n + ": " + tulip::preset_description(n) + "\n";
  h += "Multiply-adds count linear layers, convolutions and the QK^T and AV attention matmuls of one image;\n"
       "norms, softmax and activations are not counted.";
  return h;
}

tulip::cli::Registrar reg(
    {"info", "Architecture, per-stage shapes, parameters and multiply-adds of a checkpoint or preset",
     [](CLI::App& app) -> std::function<int()> {
       auto o = std::make_shared<Options>();
       auto* ck = tulip::cli::add_checkpoint(app, o->checkpoint, "");
       tulip::cli::add_config(app, o->config);
       auto* pr = tulip::cli::add_shape(app, o->preset, o->low, o->high, "Preset name (see below)");
       ck->excludes(pr);
       app.footer(presets_help());
       return [o] { return run(*o); };
     }});

}  // namespace cmd_info
