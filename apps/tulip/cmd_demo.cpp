// tulip demo: the whole pipeline on the embedded default (simulated KITTI
// scans): simulate, train a small TULIP, evaluate it against bilinear,
// nearest and the untrained network, write a report; then a real KITTI scan
// through the demo network and the shipped model beside bilinear. A second
// run reuses the dataset and the trained checkpoint that are already there.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "apps/tulip/command.h"
#include "apps/tulip/shared_options.h"
#include "apps/tulip/demo_model.h"
#include "infer/evaluate.h"
#include "infer/shipped_models.h"
#include "lidar/projection.h"
#include "lidar/scan_io.h"
#include "model/checkpoint.h"
#include "model/device.h"
#include "model/tulip.h"
#include "sim/dataset.h"
#include "train/trainer.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/progress.h"
#include "util/stop_signal.h"

namespace fs = std::filesystem;

namespace tulip::cli {
namespace cmd_demo {  // named per file: the CLI is a unity build

struct DemoArgs {
  std::string out = "demo";
  std::string real;  // a real 64-beam KITTI scan; default the one that ships
  // About 10 minutes of training: a fresh `make demo` then ends within 15
  // (IoU keeps growing with steps: 0.454 after 6 min, 0.510 after 30).
  double minutes = 10.0;
  double warmup_minutes = -1;  // < 0: minutes / 40
  // Measured for this network and budget: batch 1 on one thread
  // beat batch 2 on one or two threads and two ranks of batch 1 or 2 on every
  // metric, its ops being too small for a second thread; lr 2e-3 trained
  // worse and 4e-3 collapsed in warmup.
  double lr = 3e-3;
  int train = 320, val = 16, batch = 1, threads = 0, train_threads = 1, report_frames = 3, embed_dim = 16, crop = 256;
  double drop_path = 0;  // > 0 lets --mc sample sub-networks
  int mc = 0;            // Monte-Carlo dropout passes of an extra "tulip MC" row (0: none)
  uint64_t seed = 2024;
  bool quiet = false;
};

const char* const kRealScan = "examples/real/kitti_000000.bin";

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// evaluate_split, all of it: Ctrl-C stops the demo there rather than report
// part of the frames.
EvalResult evaluate_whole(const EvalOptions& e, const std::function<void(size_t, size_t)>& progress = {}) {
  EvalResult r = evaluate_split(e, progress);
  if (r.stopped()) throw Interrupted("the trained network is kept; run `tulip demo` again to evaluate it");
  return r;
}

// A real 64-beam scan, projected as the reference does; rows 0, 4, 8, ... are
// the 16-beam input. The demo network and the shipped model beside bilinear,
// official protocol, and a report of the frame. null when no scan is found.
nlohmann::json real_scan(const DemoArgs& a, const fs::path& out, const std::string& demo_net) {
  const std::string scan = a.real.empty() ? find_shipped_file(kRealScan) : a.real;
  if (scan.empty()) {
    std::printf("[5/5] no real scan: %s is not beside this binary or its source tree (give --real)\n", kRealScan);
    return nullptr;
  }
  std::printf("[5/5] a real scan: %s (64-beam HDL-64E; rows 0, 4, 8, ... of its projection in, the rest to predict)\n",
              scan.c_str());
  const fs::path data = out / "real";
  fs::create_directories(data / "val");
  const SensorProfile kitti = builtin_profile("kitti");
  write_range_image((data / "val" / "000000.npy").string(), project(read_scan(scan), kitti));
  EvalOptions e;
  e.data = data.string();
  e.model.profile = "kitti";
  e.methods = {"bilinear"};
  e.keep_samples = 1;
  EvalResult r = evaluate_whole(e);
  e.methods = {"tulip"};
  e.model.checkpoint = demo_net;
  append_method(r, evaluate_whole(e), "tulip", "demo net");
  const std::string shipped = find_shipped_model("kitti");
  if (!shipped.empty()) {
    e.model.checkpoint = shipped;
    append_method(r, evaluate_whole(e), "tulip", "shipped");
    std::printf("  shipped model: %s\n", shipped.c_str());
  }
  std::printf("%s", comparison_table(r).c_str());
  ReportInput in = report_input(r);
  in.title = "tulip demo: a real KITTI scan (" + fs::path(scan).filename().string() + "), 16 -> 64 beams";
  std::printf("  report: %s\n", write_report((out / "report_real").string(), in).c_str());
  e.methods = r.methods;
  return summary_json(r, e);
}

// 1. The simulated dataset (reused when it is there, complete).
void simulate_step(const DemoArgs& a, const fs::path& data, const SensorProfile& profile) {
  if (fs::exists(data / "dataset.json")) {
    std::printf("[1/5] reusing the simulated dataset in %s\n", data.c_str());
    return;
  }
  std::printf("[1/5] simulating %d training + %d held-out KITTI-profile scans (other scene seeds) into %s\n",
              a.train, a.val, data.c_str());
  DatasetSpec spec;
  spec.out_dir = data.string();
  spec.profile = profile;
  spec.scene = default_scene_config(profile);
  spec.train = a.train;
  spec.val = a.val;
  spec.seed = a.seed;
  spec.previews = 2;
  spec.overwrite = true;  // without dataset.json it is what an interrupted run left
  Progress line;
  simulate_dataset(spec, [&](const DatasetProgress& p) {
    if (!a.quiet) line.update(strprintf("  %d/%d scans, %.1f scans/s", p.done, p.total, p.scans_per_s));
  });
  line.finish();
}

// A finished training run of `cfg` is in `run_dir` (and its whole-scan network beside it).
bool trained_already(const fs::path& last, const fs::path& trained, const ModelConfig& cfg) {
  if (!fs::exists(last) || !fs::exists(trained)) return false;
  Checkpoint ck = read_checkpoint(last.string());
  auto tr = ck.get("tulip_train");
  auto fin = tr ? tr->get("finished") : nullptr;
  return fin && fin->is(pickle::Kind::boolean) && fin->b && ck.config && *ck.config == cfg;
}

TrainOptions demo_train_options(const DemoArgs& a, const fs::path& data, const fs::path& run_dir,
                                const SensorProfile& profile, const ModelConfig& cfg) {
  TrainOptions o;
  o.data = data.string();
  o.out = run_dir.string();
  o.profile = profile;
  o.model = cfg;
  o.model_name = "demo (tulip_base structure, C=" + std::to_string(cfg.embed_dim) + ")";
  o.batch = a.batch;
  o.crop_width = a.crop;
  o.lr = a.lr;
  o.seed = a.seed;
  o.val_frames = 4;
  o.save_every = 0;
  o.workers = 1;
  o.threads = a.train_threads;
  o.quiet = a.quiet;
  // The schedule runs over the time budget, not a step count: whatever the
  // machine's speed, the cosine ends when the budget does.
  o.budget_minutes = a.minutes;
  o.warmup_minutes = a.warmup_minutes >= 0 ? a.warmup_minutes : a.minutes / 40;
  o.epochs = 1000000;  // an upper bound only
  o.eval_every = 10;
  if (fs::exists(run_dir / "last.pth")) o.resume = run_dir.string();  // an interrupted run spends the time it has left
  return o;
}

// 2. Training on crops for the time budget, then the weights in the
// whole-scan network. False when interrupted.
bool train_step(const DemoArgs& a, const fs::path& data, const fs::path& run_dir, const fs::path& trained,
                const SensorProfile& profile) {
  const ModelConfig cfg = demo_model(a.embed_dim, a.crop, a.drop_path),
                    full = demo_model(a.embed_dim, profile.cols, a.drop_path);
  const fs::path last = run_dir / "last.pth";
  if (trained_already(last, trained, cfg)) {
    std::printf("[2/5] reusing the trained network %s\n", trained.c_str());
    return true;
  }
  const TrainOptions o = demo_train_options(a, data, run_dir, profile, cfg);
  std::printf("[2/5] training TULIP (C=%lld, %lld parameters) on %d-column crops, batch %d, for %.1f min "
              "(warmup + cosine over the time)\n",
              (long long)cfg.embed_dim, (long long)TulipNet(cfg)->parameter_count(), a.crop, a.batch, a.minutes);
  Distributed single(DistEnv{}, torch::kCPU);
  const TrainResult r = train(o, single);
  std::printf("  loss %.4f -> %.4f over %lld steps (%.4f s a step, median), %.1f min of training\n", r.first_loss,
              r.last_loss, (long long)r.steps, r.step_seconds, r.train_seconds / 60);
  if (r.interrupted) {
    std::printf("interrupted; run `tulip demo` again to continue\n");
    return false;
  }
  TulipNet net = make_tulip(full, a.seed);
  load_state_dict(*net, read_checkpoint(last.string()).model, last.string());
  save_checkpoint(trained.string(), *net);
  std::printf("  whole-scan network (%lldx%lld -> %lldx%lld): %s\n", (long long)full.img_size[0],
              (long long)full.img_size[1], (long long)full.target_img_size[0], (long long)full.target_img_size[1],
              trained.c_str());
  return true;
}

// 3. One protocol on the held-out scans: the trained network, bilinear,
// nearest, MC dropout and the untrained network.
EvalResult evaluate_protocol(const DemoArgs& a, const fs::path& data, const fs::path& trained,
                             const fs::path& untrained, Protocol p, nlohmann::json& summary) {
  EvalOptions e;
  e.data = data.string();
  e.model.profile = "kitti";
  e.protocol = p;
  e.methods = {"tulip", "bilinear", "nearest"};
  e.keep_samples = p == Protocol::Official ? a.report_frames : 0;
  e.model.checkpoint = trained.string();
  Progress line;
  EvalResult r = evaluate_whole(e, [&](size_t d, size_t n) {
    if (!a.quiet) line.update(strprintf("  %s: %zu/%zu frames", protocol_name(p), d, n));
  });
  line.finish();
  e.methods = {"tulip"};
  if (a.mc > 0) {
    EvalOptions m = e;
    m.model.mc_passes = a.mc;
    append_method(r, evaluate_whole(m), "tulip", "tulip MC" + std::to_string(a.mc));
  }
  e.model.checkpoint = untrained.string();
  append_method(r, evaluate_whole(e), "tulip", "untrained");
  if (!a.quiet) std::fprintf(stderr, "\n");
  std::printf("\nprotocol: %s\n%s", protocol_name(p), comparison_table(r).c_str());
  summary[protocol_name(p)] = summary_json(r, e);
  return r;
}

int run(const DemoArgs& a) {
  const auto t0 = Clock::now();
  std::setvbuf(stdout, nullptr, _IOLBF, 0);  // progress in order with stderr's, also into a log file
  configure_threads(a.threads);
  const fs::path out = a.out, data = out / "data", run_dir = out / "run", report = out / "report";
  const fs::path untrained = out / "untrained.pth", trained = out / "tulip.pth";
  fs::create_directories(out);
  const SensorProfile profile = builtin_profile("kitti");
  install_stop_handlers();  // each step stops cleanly, and a second run goes on from what is done

  simulate_step(a, data, profile);
  if (!fs::exists(untrained))
    save_checkpoint(untrained.string(), *make_tulip(demo_model(a.embed_dim, profile.cols, a.drop_path), a.seed));
  if (!train_step(a, data, run_dir, trained, profile)) return 0;

  std::printf("[3/5] evaluating on %d held-out scans\n", a.val);
  nlohmann::json summary = nlohmann::json::object();
  const EvalResult official = evaluate_protocol(a, data, trained, untrained, Protocol::Official, summary);
  evaluate_protocol(a, data, trained, untrained, Protocol::Valid, summary);

  // 4. Report.
  ReportInput in = report_input(official);
  in.title = "tulip demo: simulated KITTI, 16 -> 64 beams";
  const std::string html = write_report(report.string(), in);
  std::printf("\n[4/5] report: %s\n", html.c_str());

  // 5. A real scan.
  if (nlohmann::json real = real_scan(a, out, trained.string()); !real.is_null()) summary["real_scan"] = real;
  write_atomic((out / "summary.json").string(), summary.dump(1) + "\n");
  std::printf("\nsummary: %s\ntotal %.1f min\n", (out / "summary.json").c_str(), since(t0) / 60);
  return 0;
}

Registrar reg({"demo", "The main job: simulate scans, train a small TULIP, compare with bilinear, write a report",
               [](CLI::App& app) {
                 auto a = std::make_shared<DemoArgs>();
                 cli::add_output(app, a->out, "Output folder (reused by a second run)")->capture_default_str();
                 app.add_option("--minutes", a->minutes, "Training time budget")->capture_default_str();
                 app.add_option("--train", a->train, "Simulated training scans")->capture_default_str();
                 app.add_option("--val", a->val, "Held-out scans")->capture_default_str();
                 app.add_option("--batch", a->batch, "Training batch")->capture_default_str();
                 app.add_option("--lr", a->lr, "Peak learning rate")->capture_default_str();
                 app.add_option("--warmup-minutes", a->warmup_minutes, "Linear warmup (default: --minutes / 40)");
                 app.add_option("--embed-dim", a->embed_dim, "Channels of the demo network")->capture_default_str();
                 app.add_option("--drop-path", a->drop_path, "Drop path rate of the demo network")->capture_default_str();
                 app.add_option("--mc", a->mc, "Also evaluate tulip with N Monte-Carlo dropout passes (needs --drop-path > 0)")
                     ->capture_default_str();
                 app.add_option("--crop-width,--crop", a->crop, "Training crop width (columns)")->capture_default_str();
                 app.add_option("--report-frames", a->report_frames, "Frames shown in the report")->capture_default_str();
                 cli::add_threads(app, a->threads, "Compute threads of simulation and evaluation");
                 app.add_option("--train-threads", a->train_threads,
                                "Compute threads of training (0 = all; the small network trains fastest on one)")
                     ->capture_default_str();
                 app.add_option("--seed", a->seed)->capture_default_str();
                 app.add_option("--real", a->real,
                                "A real 64-beam KITTI scan (.bin) for the last step (default: the one that ships, "
                                "examples/real/kitti_000000.bin)");
                 cli::add_quiet(app, a->quiet);
                 return std::function<int()>([a] {
                   if (a->minutes <= 0 || a->lr <= 0 || a->train < a->batch || a->val < 1 || a->batch < 1)
                     throw UsageError("--minutes > 0, --lr > 0, --train >= --batch, --val >= 1 and --batch >= 1 are needed");
                   if (a->drop_path < 0 || a->drop_path >= 1 || a->mc < 0)
                     throw UsageError("--drop-path must be in [0, 1) and --mc >= 0");
                   // The demo network has no dropout: without drop path every pass is the same.
                   if (a->mc > 0 && a->drop_path == 0) throw UsageError("--mc needs --drop-path > 0");
                   if (a->crop < 256 || a->crop > 1024 || a->crop % 256 != 0)
                     throw UsageError("--crop must be 256, 512, 768 or 1024 (whole 2x8 windows at every stage)");
                   return run(*a);
                 });
               }});

}  // namespace cmd_demo
}  // namespace tulip::cli
