// `tulip simulate`: a synthetic dataset of street scans in the reference
// layout (sim/dataset.h), the default data of the demo, tests and benchmarks.
#include <cstdio>
#include <iostream>
#include <memory>

#include "apps/tulip/command.h"
#include "apps/tulip/shared_options.h"
#include "sim/dataset.h"
#include "util/error.h"
#include "util/progress.h"
#include "util/stop_signal.h"

namespace tulip::cli {
namespace cmd_simulate {  // named per file: the CLI is a unity build

struct SimulateArgs {
  std::string profile = "kitti", out, format = "npy", style = "any";
  int rows = 0, cols = 0, train = 0, val = 0, preview = 0, threads = 0;
  uint64_t seed = 0;
  bool noise_free = false, force = false, quiet = false;
  float range_noise = -1.f, dropout = -1.f;
};

SceneStyle style_from_name(const std::string& s) {
  if (s == "any") return SceneStyle::Any;
  if (s == "dense") return SceneStyle::Dense;
  if (s == "suburban") return SceneStyle::Suburban;
  if (s == "open") return SceneStyle::Open;
  throw UsageError("--style: '" + s + "' is not one of any, dense, suburban, open");
}

int run_simulate(const SimulateArgs& a) {
  DatasetSpec spec;
  spec.profile = resolve_profile(a.profile, a.rows, a.cols);
  spec.scene = default_scene_config(spec.profile);
  spec.scene.style = style_from_name(a.style);
  spec.sim = a.noise_free ? SimConfig::noise_free() : SimConfig{};
  if (a.range_noise >= 0.f) spec.sim.range_noise_m = a.range_noise;
  if (a.dropout >= 0.f) spec.sim.dropout_random = a.dropout;
  spec.out_dir = a.out, spec.format = a.format, spec.train = a.train, spec.val = a.val;
  spec.seed = a.seed, spec.previews = a.preview, spec.threads = a.threads, spec.overwrite = a.force;
  DatasetProgress last;
  Progress line;
  install_stop_handlers();  // Ctrl-C: the scans in hand are dropped, the old dataset kept
  simulate_dataset(spec, [&](const DatasetProgress& p) {
    last = p;
    if (!a.quiet) line.update(strprintf("simulate: %d/%d scans, %.1f scans/s", p.done, p.total, p.scans_per_s));
  });
  line.finish();
  std::printf("wrote %d train + %d val %s scans (%s %dx%d%s) to %s in %.1f s, %.1f scans/s\n", a.train, a.val,
              a.format.c_str(), spec.profile.name.c_str(), spec.profile.rows, spec.profile.cols,
              a.noise_free ? ", noise-free" : "", a.out.c_str(), last.seconds, last.scans_per_s);
  return 0;
}

Registrar reg({"simulate", "Simulate a LiDAR dataset of procedural street scenes (train/ val/ dataset.json)",
               [](CLI::App& app) {
                 auto a = std::make_shared<SimulateArgs>();
                 cli::add_profile(app, a->profile, "default kitti");
                 app.add_option("--rows", a->rows, "image rows (carla: 16..256; default the profile's)");
                 app.add_option("--cols", a->cols, "image columns (carla: 1024/2048/4096)");
                 cli::add_output(app, a->out, "dataset folder to create")->required();
                 app.add_option("--train", a->train, "number of training scans");
                 app.add_option("--val", a->val, "number of validation scans (scenes disjoint from train)");
                 app.add_option("--seed", a->seed, "base seed (default 0)");
                 app.add_flag("--noise-free", a->noise_free, "exact ranges, no dropouts (CARLA-like)");
                 app.add_option("--range-noise", a->range_noise, "Gaussian range noise sigma in m (default 0.02)");
                 app.add_option("--dropout", a->dropout, "random beam dropout probability (default 0.02)");
                 app.add_option("--style", a->style, "scene style: any, dense, suburban, open (default any)");
                 app.add_option("--preview", a->preview, "write PNG previews of the first K range images");
                 app.add_option("--format", a->format, "npy (range images, default) or bin, pcd, ply (points)");
                 cli::add_threads(app, a->threads, "Worker threads");
                 app.add_flag("--force", a->force, "replace an existing dataset in --out");
                 cli::add_quiet(app, a->quiet);
                 return [a] { return run_simulate(*a); };
               }});

}  // namespace cmd_simulate
}  // namespace tulip::cli
