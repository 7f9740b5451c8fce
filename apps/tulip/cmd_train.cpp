// tulip train: the reference's training recipe on a reference-layout dataset.
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <nlohmann/json.hpp>

#include "apps/tulip/command.h"
#include "apps/tulip/shared_options.h"
#include "apps/tulip/options.h"
#include "infer/shipped_models.h"
#include "lidar/profile.h"
#include "model/checkpoint.h"
#include "model/config.h"
#include "train/architecture.h"
#include "train/distributed.h"
#include "train/state.h"
#include "train/trainer.h"
#include "util/atomic_file.h"
#include "util/config_file.h"
#include "util/error.h"
#include "util/stop_signal.h"

namespace tulip::cli {
namespace cmd_train {  // named per file: the CLI is a unity build

// A free TCP port on loopback for the local rendezvous.
int free_port() {
  int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  socklen_t len = sizeof a;
  int port = 29500;
  if (fd >= 0 && ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0 &&
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) == 0)
    port = ntohs(a.sin_port);
  if (fd >= 0) ::close(fd);
  return port;
}

struct Args {
  TrainOptions o;
  std::string profile = "kitti", preset, config, run_config, model = "tulip";
  nlohmann::json run_model_config;  // a run config's model_config, read once the model kind is known
  std::optional<NetworkSpec> resumed;  // the --resume checkpoint's network (LiDAR-SR, ILN), read once
  std::vector<int> low, high, window, patch;
  int embed_dim = 0;
  std::vector<int> depths, heads;
  double drop_path = -1, drop = -1, attn_drop = -1;
  bool no_cp = false, no_pu = false, no_ps = false, no_log = false, no_amp = false;
  int nproc = 1;
  std::vector<std::string> argv;
};

// Values of a run config (JSON or YAML, keys = long option names with '_' or '-')
// fill the options the command line left unset.
void apply_run_config(CLI::App& app, Args& a) {
  if (a.run_config.empty()) return;
  const nlohmann::json j = read_config_file(a.run_config);
  if (!j.is_object()) throw file_error(a.run_config, "a run config must be a JSON object or YAML mapping");
  for (auto& [key, v] : j.items()) {
    std::string name = key;
    for (auto& c : name)
      if (c == '_') c = '-';
    if (key == "model_config") {
      if (a.preset.empty() && a.config.empty()) {
        a.run_model_config = v;
        a.config = "(run config)";
      }
      continue;
    }
    // Older run.json files hold the preset's name under "model".
    if (key == "model" && (!v.is_string() || !is_kind_name(v.get<std::string>()))) continue;
    CLI::Option* opt = nullptr;
    try {
      opt = app.get_option("--" + name);
    } catch (const CLI::OptionNotFound&) {
      continue;  // informational keys (world_size, amp, model...)
    }
    if (opt->count() > 0) continue;
    std::vector<std::string> vals;
    if (v.is_array()) {
      for (auto& x : v) vals.push_back(x.is_string() ? x.get<std::string>() : x.dump());
    } else if (v.is_boolean()) {
      if (!v.get<bool>()) continue;
      vals.push_back("true");
    } else {
      vals.push_back(v.is_string() ? v.get<std::string>() : v.dump());
    }
    opt->clear();
    for (auto& s : vals) opt->add_result(s);
    opt->run_callback();
  }
}

// What the options ask of the network (train/architecture.h assembles it).
ArchitectureRequest architecture_request(const Args& a, ModelKind kind) {
  ArchitectureRequest r;
  r.kind = kind;
  r.preset = a.preset;
  if (a.config == "(run config)") {
    r.config = a.run_model_config;
    r.config_source = a.run_config;
  } else {
    r.config_file = a.config;
  }
  r.init = a.o.init;
  r.resume = a.o.resume;
  r.resumed = a.resumed;
  TulipOverrides& t = r.tulip;
  t.window = a.window;
  t.patch = a.patch;
  t.embed_dim = a.embed_dim;
  t.depths = a.depths;
  t.heads = a.heads;
  t.drop_path = a.drop_path;
  t.attn_drop = a.attn_drop;
  t.plain_patch_embedding = a.no_cp;
  t.patch_expanding = a.no_pu;
  t.expanding_head = a.no_ps;
  t.no_log = a.no_log;
  (kind == ModelKind::tulip ? t.drop : r.dropout) = a.drop;
  return r;
}

void add_data_options(CLI::App& app, Args& a) {
  auto& o = a.o;
  app.add_option("--data", o.data, "Dataset root (train/ val/ of H x W x 2 .npy, or a CARLA tree)")
      ->required();
  app.add_option("--low-data", o.low_data, "Separate low-res root (default: rows 0,f,2f of --data)");
  cli::add_profile(app, a.profile)
      ->capture_default_str();
  cli::add_output(app, o.out, "Run folder: checkpoints, log.jsonl, run.json")->required();
}

void add_model_options(CLI::App& app, Args& a) {
  auto& o = a.o;
  app.add_option("--model", a.model, "tulip | lidarsr | iln (the paper's baselines)")
      ->capture_default_str();
  cli::add_shape(app, a.preset, a.low, a.high,
            "tulip_base (default) | tulip_large | swin_unet | model1 | model2 | model3 | model4",
            "Input H W (default: profile rows / factor, profile cols)", "Target H W (default: the profile's)");
  app.add_option("--config", a.config, "Model config JSON (keys of fixtures/parity/*/config.json)");
  app.add_option("--run-config", a.run_config, "JSON or YAML (.yaml/.yml) of these options, e.g. a run's run.json");
  app.add_option("--factor", o.factor, "Vertical upsampling factor")->capture_default_str();
  app.add_option("--window", a.window, "Window Mh Mw")->expected(2);
  app.add_option("--patch", a.patch, "Patch ph pw")->expected(2);
  app.add_option("--embed-dim", a.embed_dim, "Channels of stage 0");
  app.add_option("--depths", a.depths, "Swin blocks per stage");
  app.add_option("--heads", a.heads, "Attention heads per stage");
  app.add_option("--drop-path", a.drop_path, "Drop path rate");
  app.add_option("--drop", a.drop, "Dropout rate");
  app.add_option("--attn-drop", a.attn_drop, "Attention dropout rate");
  app.add_flag("--no-circular-padding", a.no_cp, "Plain patch embedding");
  app.add_flag("--no-patch-unmerging", a.no_pu, "Patch expanding instead of unmerging");
  app.add_flag("--no-pixel-shuffle", a.no_ps, "Patch-expanding head instead of pixel shuffle");
  app.add_flag("--no-log", a.no_log, "Train on normalized range, not log1p");
}

void add_schedule_options(CLI::App& app, Args& a) {
  auto& o = a.o;
  app.add_option("--epochs", o.epochs)->capture_default_str();
  app.add_option("--batch", o.batch, "Batch per process")->capture_default_str();
  app.add_option("--accum-iter", o.accum_iter, "Gradient accumulation steps")->capture_default_str();
  app.add_option("--lr", o.lr)->capture_default_str();
  app.add_option("--min-lr", o.min_lr)->capture_default_str();
  app.add_option("--warmup-epochs", o.warmup_epochs)->capture_default_str();
  app.add_option("--weight-decay", o.weight_decay)->capture_default_str();
  app.add_option("--crop-width", o.crop_width, "Train on random crops of this width")->capture_default_str();
  app.add_flag("--roll", o.roll, "Random horizontal roll (same for input and target)");
}

void add_run_options(CLI::App& app, Args& a) {
  auto& o = a.o;
  app.add_option("--seed", o.seed)->capture_default_str();
  cli::add_device(app, o.device);
  auto* no_amp = app.add_flag("--no-amp", a.no_amp, "No fp16 autocast on CUDA");
  app.add_flag("--amp", o.cpu_amp,
               "Mixed precision on the CPU too: bf16 autocast, fp32 master weights (fast where the CPU has native "
               "bf16; on CUDA fp16 autocast is on by default)")
      ->excludes(no_amp);
  app.add_option("--workers", o.workers, "Data loading threads")->capture_default_str();
  cli::add_threads(app, o.threads, "Compute threads per process")->capture_default_str();
  app.add_option("--eval-every", o.eval_every, "Validate every K epochs (0 = never)")->capture_default_str();
  app.add_option("--save-every", o.save_every, "checkpoint-<epoch>.pth every K epochs")->capture_default_str();
  app.add_option("--keep", o.keep_checkpoints, "Keep only the newest K checkpoint-<epoch>.pth (0 = all)");
  app.add_option("--val-frames", o.val_frames, "Validate on the first N frames (0 = all)");
  app.add_option("--init", o.init,
                 "Start from this checkpoint's weights (fine-tuning; a shipped model's name such as "
                 "kitti-sim works): its architecture unless --preset/--config, new optimizer and "
                 "schedule");
  app.add_option("--resume", o.resume, "Run folder (its last.pth) or .pth to continue from");
  app.add_option("--budget-minutes", o.budget_minutes,
                 "Schedule by training time: cosine over this many minutes, then stop (epochs = upper bound)");
  app.add_option("--warmup-minutes", o.warmup_minutes, "Linear warmup of a --budget-minutes schedule");
  app.add_option("--max-minutes", o.max_minutes, "Stop and save after this wall time");
  app.add_option("--max-steps", o.max_steps, "Stop and save after this many optimizer steps");
  app.add_option("--nproc", a.nproc, "Start N local ranks (Gloo on CPU, NCCL on CUDA)")->capture_default_str();
  cli::add_quiet(app, o.quiet);
}

// This command line again in N workers, without --nproc.
int launch_ranks(int nproc) {
  std::vector<std::string> argv;
  const auto& all = original_args();
  for (size_t i = 0; i < all.size(); ++i) {
    if (all[i] == "--nproc") {
      ++i;
      continue;
    }
    if (all[i].rfind("--nproc=", 0) == 0) continue;
    argv.push_back(all[i]);
  }
  std::cerr << "starting " << nproc << " local ranks\n";
  return launch_local_workers(nproc, argv, free_port());
}

// The profile at the target size and the network's low / high sizes (the crop's width when cropping).
std::pair<Size2, Size2> image_sizes(Args& a) {
  auto& o = a.o;
  o.profile = resolve_profile(a.profile);
  if (a.high.empty()) a.high = {o.profile.rows, o.profile.cols};
  if (a.high[0] != o.profile.rows) o.profile = resolve_profile(a.profile, a.high[0], a.high[1]);
  if (a.low.empty()) a.low = {a.high[0] / o.factor, a.high[1]};
  if (a.low[0] * o.factor != a.high[0]) throw UsageError("--low rows x --factor must equal --high rows");
  const int w = o.crop_width > 0 ? o.crop_width : a.high[1];
  return {Size2{a.low[0], w}, Size2{a.high[0], w}};
}

// The network to train: a resumed run is the kind it was, else --model.
void choose_network(CLI::App& app, Args& a, Size2 low, Size2 high) {
  auto& o = a.o;
  if (!o.resume.empty() && (app.get_option("--model")->count() == 0 || a.model != "tulip")) {
    a.resumed = read_checkpoint(resume_path(o.resume)).network;
    if (a.resumed && app.get_option("--model")->count() == 0) a.model = a.resumed->name();
  }
  const ModelKind kind = parse_kind(a.model);
  const Architecture arch = training_architecture(architecture_request(a, kind), low, high);
  o.model = arch.spec;
  o.model_name = arch.name;
  // The baselines' authors trained with Adam at 1e-4 and no weight decay.
  if (kind != ModelKind::tulip && app.get_option("--lr")->count() == 0) o.lr = 1e-4;
  if (kind != ModelKind::tulip && app.get_option("--weight-decay")->count() == 0) o.weight_decay = 0;
}

void print_result(const TrainResult& r) {
  std::cout << "trained " << r.epochs_done << " epochs, " << r.steps << " steps; loss " << r.first_loss << " -> "
            << r.last_loss;
  if (r.step_seconds > 0) std::cout << "; " << r.step_seconds << " s a step (median)";
  if (r.best_val_mae_m >= 0) std::cout << "; best val MAE " << r.best_val_mae_m << " m";
  std::cout << "\ncheckpoint: " << r.last_checkpoint << "\n";
}

int run(CLI::App& app, Args& a) {
  auto& o = a.o;
  apply_run_config(app, a);  // first: it may set any option below
  if (a.nproc > 1 && !std::getenv("WORLD_SIZE")) return launch_ranks(a.nproc);
  const DistEnv env = DistEnv::from_environment();
  const auto [low, high] = image_sizes(a);
  if (!o.init.empty()) o.init = resolve_checkpoint(o.init);
  choose_network(app, a, low, high);
  o.amp = !a.no_amp;
  if (o.cpu_amp && o.device == "cpu") check_cpu_bf16();
  if (o.device == "cuda" && env.world_size > 1) o.device = "cuda:" + std::to_string(env.local_rank);
  install_stop_handlers();
  Distributed dist(env, torch::Device(o.device.rfind("cuda", 0) == 0 ? torch::kCUDA : torch::kCPU));
  const TrainResult r = train(o, dist);
  if (dist.is_main()) print_result(r);
  return 0;
}

Registrar reg({"train", "Train TULIP on a dataset (single process, --nproc N local ranks, or torchrun variables)",
               [](CLI::App& app) {
                 auto a = std::make_shared<Args>();
                 add_data_options(app, *a);
                 add_model_options(app, *a);
                 add_schedule_options(app, *a);
                 add_run_options(app, *a);
                 return std::function<int()>([a, &app]() { return run(app, *a); });
               }});

}  // namespace cmd_train
}  // namespace tulip::cli
