// Options that every command spells the same way, declared once. No
// LibTorch here: commands that do not run a network include only this.
#pragma once
#include <CLI/CLI.hpp>
#include <string>
#include <vector>

#include "lidar/profile.h"

namespace tulip::cli {

// --profile is the sensor in every command; `use` says what the command does with it.
inline CLI::Option* add_profile(CLI::App& app, std::string& profile, const std::string& use = "") {
  return app.add_option("--profile", profile,
                        "The sensor: " + builtin_profile_names() + ", a profile .json or an Ouster metadata .json" +
                            (use.empty() ? "" : "; " + use));
}

// --out (alias --output): where the command writes.
inline CLI::Option* add_output(CLI::App& app, std::string& out, const std::string& what) {
  return app.add_option("--out,--output", out, what);
}

inline CLI::Option* add_quiet(CLI::App& app, bool& quiet) {
  return app.add_flag("--quiet,-q", quiet, "No progress line");
}

// --threads: compute (or worker) threads; 0 = all cores.
inline CLI::Option* add_threads(CLI::App& app, int& threads, const std::string& what = "Compute threads") {
  return app.add_option("--threads,-j", threads, what + " (0 = all cores)");
}

inline CLI::Option* add_device(CLI::App& app, std::string& device) {
  return app.add_option("--device", device, "cpu | cuda | cuda:N")->capture_default_str();
}

// The model source: --checkpoint (a .pth of tulip train or the reference, of
// any network kind, or a shipped model's name) and --config; `when_absent`
// says what an empty --checkpoint means.
inline CLI::Option* add_checkpoint(CLI::App& app, std::string& checkpoint, const std::string& when_absent) {
  return app.add_option("--checkpoint", checkpoint,
                        "Model checkpoint (.pth of tulip train or the reference: TULIP, LiDAR-SR or ILN; or a shipped "
                        "model's name such as kitti-sim)" +
                            (when_absent.empty() ? std::string() : "; default: " + when_absent));
}
inline CLI::Option* add_config(CLI::App& app, std::string& config) {
  return app.add_option("--config", config,
                        "Model config JSON (the keys of the reference's config) overriding the checkpoint's architecture");
}

// The network's shape: --preset and the --low / --high image sizes (H W).
template <class Int>
CLI::Option* add_shape(CLI::App& app, std::string& preset, std::vector<Int>& low, std::vector<Int>& high,
                       const std::string& preset_help, const std::string& low_help = "Input image H W",
                       const std::string& high_help = "Output image H W") {
  CLI::Option* p = app.add_option("--preset", preset, preset_help);
  app.add_option("--low", low, low_help)->expected(2);
  app.add_option("--high", high, high_help)->expected(2);
  return p;
}

}  // namespace tulip::cli
