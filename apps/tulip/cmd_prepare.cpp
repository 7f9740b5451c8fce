// `tulip prepare kitti|durlar`: raw drives -> the reference dataset layout.
#include <chrono>
#include <iostream>
#include <thread>

#include "apps/tulip/command.h"
#include "lidar/prepare.h"
#include "util/error.h"
#include "util/progress.h"

namespace tulip::cli {
namespace cmd_prepare {  // named per file: the CLI is a unity build

struct PrepareArgs {
  std::string raw, out;
  KittiPrepareOptions kitti;
  int threads = int(std::max(1u, std::thread::hardware_concurrency()));
  bool force = false, quiet = false;
};

int run(const PrepareArgs& a, const PreparePlan& plan, const SensorProfile& profile) {
  std::cerr << "prepare " << profile.name << ": " << plan.train.size() << " train + " << plan.val.size()
            << " val frames -> " << a.out << " (" << a.threads << " threads)\n";
  const auto t0 = std::chrono::steady_clock::now();
  double last = -1;
  Progress line;
  auto progress = [&](size_t done, size_t total) {
    if (a.quiet) return;
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (done != total && s - last < 0.25) return;  // a terminal redraw 4 times a second is plenty
    last = s;
    line.update(strprintf("  %zu/%zu frames, %.1f frames/s", done, total, s > 0 ? double(done) / s : 0.0));
  };
  const PrepareResult r = build_dataset(plan, profile, a.out, a.threads, a.force, progress);
  line.finish();
  std::printf("prepared %zu frames (%zu train, %zu val) in %.2f s: %.1f frames/s\n", r.frames, plan.train.size(),
              plan.val.size(), r.seconds, r.seconds > 0 ? double(r.frames) / r.seconds : 0.0);
  return 0;
}

void common_options(CLI::App* sub, PrepareArgs& a) {
  sub->add_option("--raw", a.raw, "raw data folder")->required();
  sub->add_option("--out", a.out, "dataset folder to create (train/, val/)")->required();
  sub->add_option("--threads,-j", a.threads, "worker threads (default: all cores)")->check(CLI::PositiveNumber);
  sub->add_flag("--force", a.force, "replace existing train/ and val/ folders");
  sub->add_flag("--quiet,-q", a.quiet, "no progress line");
}

Registrar reg({"prepare", "Build a train/val dataset of range images from raw KITTI or DurLAR drives",
               [](CLI::App& app) {
                 auto a = std::make_shared<PrepareArgs>();
                 CLI::App* kitti = app.add_subcommand(
                     "kitti", "KITTI raw: <drive>/velodyne_points/data/*.bin -> 64x1024x2 .npy (seeded frame sampling)");
                 common_options(kitti, *a);
                 kitti->add_option("--train-list", a->kitti.train_list, "file of train drive names, one a line");
                 kitti->add_option("--val-list", a->kitti.val_list, "file of val drive names, one a line");
                 kitti->add_option("--num-train", a->kitti.num_train, "train frames (default 20000)");
                 kitti->add_option("--num-val", a->kitti.num_val, "val frames (default 2500)");
                 kitti->add_option("--seed", a->kitti.seed, "sampling seed (default 0)");
                 CLI::App* durlar = app.add_subcommand(
                     "durlar", "DurLAR: DurLAR_<date>/ouster_points/data/*.bin -> 128x2048x2 .npy (reference split)");
                 common_options(durlar, *a);
                 app.require_subcommand(1);
                 return [a, kitti, durlar]() -> int {
                   if (kitti->parsed()) return run(*a, plan_kitti(a->raw, a->kitti), builtin_profile("kitti"));
                   if (durlar->parsed()) {
                     auto warn = [](const std::string& m) { std::cerr << "warning: " << m << "\n"; };
                     return run(*a, plan_durlar(a->raw, warn), builtin_profile("durlar"));
                   }
                   throw UsageError("prepare needs 'kitti' or 'durlar'");
                 };
               }});

}  // namespace cmd_prepare
}  // namespace tulip::cli
