// `tulip prepare kitti|durlar|scans`: raw drives, or a user's own scans or
// capture -> the reference dataset layout.
#include <chrono>
#include <iostream>
#include <thread>

#include "apps/tulip/command.h"
#include "apps/tulip/shared_options.h"
#include "apps/tulip/convert_capture.h"
#include "lidar/prepare.h"
#include "util/error.h"
#include "util/progress.h"
#include "util/stop_signal.h"

namespace tulip::cli {
namespace cmd_prepare {  // named per file: the CLI is a unity build

struct PrepareArgs {
  std::string raw, out, input, profile, fields;
  int val_every = 10;
  CaptureConvertArgs capture;
  KittiPrepareOptions kitti;
  int threads = int(std::max(1u, std::thread::hardware_concurrency()));
  bool force = false, quiet = false;
};

// Progress (Progress throttles its own redraws); total 0 = not known ahead.
std::function<void(size_t, size_t)> progress_of(const PrepareArgs& a, Progress& line) {
  const auto t0 = std::chrono::steady_clock::now();
  return [&a, &line, t0](size_t done, size_t total) {
    if (a.quiet) return;
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const double rate = s > 0 ? double(done) / s : 0.0;
    line.update(total ? strprintf("  %zu/%zu frames, %.1f frames/s", done, total, rate)
                      : strprintf("  %zu frames, %.1f frames/s", done, rate));
  };
}

int run(const PrepareArgs& a, const PreparePlan& plan, const SensorProfile& profile) {
  std::cerr << "prepare " << profile.name << ": " << plan.train.size() << " train + " << plan.val.size()
            << " val frames -> " << a.out << " (" << a.threads << " threads)\n";
  Progress line;
  const auto progress = progress_of(a, line);
  install_stop_handlers();  // Ctrl-C: the splits in hand are dropped, the old ones kept
  const PrepareResult r = build_dataset(plan, profile, a.out, a.threads, a.force, progress);
  line.finish();
  std::printf("prepared %zu frames (%zu train, %zu val) in %.2f s: %.1f frames/s\n", r.frames, plan.train.size(),
              plan.val.size(), r.seconds, r.seconds > 0 ? double(r.frames) / r.seconds : 0.0);
  return 0;
}

// A user's own recordings: a folder of scans or a capture.
int run_scans(const PrepareArgs& a) {
  std::error_code ec;
  if (!std::filesystem::exists(a.input, ec)) throw file_error(a.input, "no such file or folder");
  if (a.capture.given() || is_capture_path(a.input)) {
    if (!a.capture.given()) throw UsageError(a.input + " is a capture: give --meta META.json (Ouster) or --sensor MODEL");
    if (!a.fields.empty()) throw UsageError("--fields applies to folders of raw .bin scans, not captures");
    const std::string name = !a.profile.empty() ? a.profile : !a.capture.meta.empty() ? a.capture.meta : a.capture.sensor;
    const SensorProfile profile = resolve_profile(name);
    std::cerr << "prepare " << profile.name << " from the capture " << a.input << " (every " << a.val_every
              << "th frame to val) -> " << a.out << "\n";
    Progress line;
    install_stop_handlers();
    const PrepareResult r = build_dataset_from_capture(a.input, capture_options(a.capture, a.input, profile.cols),
                                                       profile, a.out, a.val_every, a.force, progress_of(a, line));
    line.finish();
    std::printf("prepared %zu frames of %s in %.2f s\n", r.frames, a.input.c_str(), r.seconds);
    return 0;
  }
  if (a.profile.empty()) throw UsageError("--profile is needed: the sensor the scans come from");
  if (!a.fields.empty()) bin_layout("scan.bin", a.fields);  // UsageError on a bad layout, before any work
  return run(a, plan_scans(a.input, a.val_every, ReadOptions{a.fields}), resolve_profile(a.profile));
}

void common_options(CLI::App* sub, PrepareArgs& a, bool raw = true) {
  if (raw) sub->add_option("--raw", a.raw, "raw data folder")->required();
  cli::add_output(*sub, a.out, "dataset folder to create (train/, val/)")->required();
  sub->add_option("--threads,-j", a.threads, "worker threads (default: all cores)")->check(CLI::PositiveNumber);
  sub->add_flag("--force", a.force, "replace existing train/ and val/ folders");
  cli::add_quiet(*sub, a.quiet);
}

Registrar reg({"prepare", "Build a train/val dataset of range images from raw KITTI or DurLAR drives, or your own scans",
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
                 CLI::App* scans = app.add_subcommand(
                     "scans", "Your recordings: a folder of scans (.bin .pcd .ply, subfolders too) or a capture "
                              "(.pcap with --meta or --sensor) -> the same layout, projected with --profile");
                 common_options(scans, *a, /*raw=*/false);
                 scans->add_option("--input", a->input, "folder of scans, or a .pcap capture")->required();
                 cli::add_profile(*scans, a->profile, "captures: default the --meta file or the --sensor model");
                 scans->add_option("--val-every", a->val_every,
                                   "every N-th scan (in sorted order) goes to val, the rest to train; 0 = no val")
                     ->capture_default_str()
                     ->check(CLI::NonNegativeNumber);
                 scans->add_option("--fields", a->fields, "raw .bin record layout (xyzi, xyzir, ...; default by name)");
                 add_capture_reader_options(*scans, a->capture);
                 app.require_subcommand(1);
                 return [a, kitti, durlar, scans]() -> int {
                   if (scans->parsed()) return run_scans(*a);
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
