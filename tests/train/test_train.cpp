#include <gtest/gtest.h>

#include <sys/resource.h>
#include <sys/statvfs.h>

#include <chrono>
#include <csignal>
#include <fstream>
#include <random>
#include <nlohmann/json.hpp>
#include <thread>

#include "eval/summary.h"
#include "infer/evaluate.h"
#include "infer/upsampler.h"
#include "model/checkpoint.h"
#include "tests/train/train_fixture.h"
#include "train/schedule.h"
#include "train/trainer.h"
#include "util/error.h"

using namespace tulip;
using namespace tulip::testing;

namespace {

#define TULIP_BEATS_EPOCHS "40"

std::vector<std::string> base_args(const std::string& cfg, const fs::path& out) {
  return {"train", "--data", small_dataset(), "--profile", "kitti", "--config", cfg, "--out", out.string(),
          "--crop-width", "128", "--batch", "2", "--lr", "2e-3", "--warmup-epochs", "1", "--workers", "1",
          "--threads", "1", "--quiet"};
}

NamedTensors weights(const fs::path& ck) { return read_checkpoint(ck.string()).model; }

double max_diff(const NamedTensors& a, const NamedTensors& b) {
  EXPECT_EQ(a.size(), b.size());
  double m = 0;
  for (size_t i = 0; i < a.size() && i < b.size(); ++i) {
    EXPECT_EQ(a[i].first, b[i].first);
    m = std::max(m, (a[i].second.to(torch::kFloat64) - b[i].second.to(torch::kFloat64)).abs().max().item<double>());
  }
  return m;
}

std::vector<nlohmann::json> log_lines(const fs::path& run, const std::string& type) {
  std::vector<nlohmann::json> out;
  std::ifstream in(run / "log.jsonl");
  std::string line;
  while (std::getline(in, line))
    if (auto j = nlohmann::json::parse(line); j["type"] == type) out.push_back(j);
  return out;
}

}  // namespace

TEST(Schedule, WarmupThenHalfCosine) {
  LrSchedule s{1.0, 0.0, 10, 110};
  EXPECT_DOUBLE_EQ(s.at(0), 0.0);
  EXPECT_DOUBLE_EQ(s.at(5), 0.5);
  EXPECT_DOUBLE_EQ(s.at(10), 1.0);
  EXPECT_NEAR(s.at(60), 0.5, 1e-12);
  EXPECT_NEAR(s.at(110), 0.0, 1e-12);
}

TEST(Train, LossFallsAndCheckpointsAreWritten) {
  auto dir = scratch("falls");
  auto args = base_args(tiny_config(dir), dir / "run");
  args.insert(args.end(), {"--epochs", "6", "--save-every", "3"});
  ASSERT_EQ(run_tulip(args, (dir / "log.txt").string()), 0) << slurp((dir / "log.txt").string());
  auto epochs = log_lines(dir / "run", "epoch");
  ASSERT_EQ(epochs.size(), 6u);
  const double first = epochs.front()["train_loss"], last = epochs.back()["train_loss"];
  EXPECT_LT(last, 0.5 * first) << "first " << first << " last " << last;
  EXPECT_TRUE(epochs.back().contains("val_mae_m"));
  for (auto f : {"checkpoint-2.pth", "checkpoint-5.pth", "last.pth", "best.pth", "run.json"})
    EXPECT_TRUE(fs::exists(dir / "run" / f)) << f;
  EXPECT_EQ(log_lines(dir / "run", "step").size(), 6u * 4u);
  // The checkpoint carries the reference's keys.
  Checkpoint ck = read_checkpoint((dir / "run" / "last.pth").string());
  for (auto k : {"model", "optimizer", "epoch", "scaler", "args"}) EXPECT_TRUE(ck.get(k)) << k;
  EXPECT_EQ(ck.get("epoch")->i, 5);
  ASSERT_TRUE(ck.config.has_value());
  EXPECT_EQ(ck.config->embed_dim, 8);
}

TEST(Train, AmpOnTheCpuTrainsInBf16KeepsFp32WeightsAndResumesExactly) {
  auto dir = scratch("amp");
  const std::string cfg = tiny_config(dir);
  auto full = base_args(cfg, dir / "full");
  full.insert(full.end(), {"--epochs", "4", "--eval-every", "0", "--amp"});
  ASSERT_EQ(run_tulip(full, (dir / "a.txt").string()), 0) << slurp((dir / "a.txt").string());
  auto epochs = log_lines(dir / "full", "epoch");
  ASSERT_EQ(epochs.size(), 4u);
  EXPECT_LT(epochs.back()["train_loss"].get<double>(), 0.7 * epochs.front()["train_loss"].get<double>());
  EXPECT_EQ(nlohmann::json::parse(slurp((dir / "full" / "run.json").string()))["amp"], true);
  for (auto& [name, t] : weights(dir / "full" / "last.pth"))
    if (t.is_floating_point()) {
      EXPECT_EQ(t.scalar_type(), torch::kFloat32) << name;
    }

  // Not the fp32 run: the same options without --amp end elsewhere.
  auto fp32 = base_args(cfg, dir / "fp32");
  fp32.insert(fp32.end(), {"--epochs", "4", "--eval-every", "0"});
  ASSERT_EQ(run_tulip(fp32, (dir / "b.txt").string()), 0) << slurp((dir / "b.txt").string());
  EXPECT_GT(max_diff(weights(dir / "full" / "last.pth"), weights(dir / "fp32" / "last.pth")), 0.0);
  EXPECT_EQ(nlohmann::json::parse(slurp((dir / "fp32" / "run.json").string()))["amp"], false);

  auto part = base_args(cfg, dir / "part");
  part.insert(part.end(), {"--epochs", "4", "--eval-every", "0", "--amp", "--max-steps", "6"});
  ASSERT_EQ(run_tulip(part, (dir / "c.txt").string()), 0) << slurp((dir / "c.txt").string());
  auto resumed = base_args(cfg, dir / "part");
  resumed.insert(resumed.end(), {"--epochs", "4", "--eval-every", "0", "--amp", "--resume", (dir / "part").string()});
  ASSERT_EQ(run_tulip(resumed, (dir / "d.txt").string()), 0) << slurp((dir / "d.txt").string());
  EXPECT_EQ(max_diff(weights(dir / "full" / "last.pth"), weights(dir / "part" / "last.pth")), 0.0);

  auto both = base_args(cfg, dir / "both");
  both.insert(both.end(), {"--amp", "--no-amp"});
  EXPECT_EQ(run_tulip(both, (dir / "e.txt").string()), 2) << slurp((dir / "e.txt").string());
  // A CPU without AVX-512 (oneDNN held to AVX2 here): a usage error, before any work.
  auto avx2 = base_args(cfg, dir / "avx2");
  avx2.insert(avx2.end(), {"--epochs", "1", "--amp"});
  ::setenv("ONEDNN_MAX_CPU_ISA", "AVX2", 1);
  const int rc = run_tulip(avx2, (dir / "f.txt").string());
  ::unsetenv("ONEDNN_MAX_CPU_ISA");
  EXPECT_EQ(rc, 2) << slurp((dir / "f.txt").string());
  EXPECT_NE(slurp((dir / "f.txt").string()).find("needs AVX-512 for bf16"), std::string::npos)
      << slurp((dir / "f.txt").string());
  EXPECT_FALSE(fs::exists(dir / "avx2" / "last.pth"));
  fs::remove_all(dir);
}

TEST(Train, YamlRunConfigFillsTheOptionsAndIsWrittenBack) {
  auto dir = scratch("yaml");
  const auto cfg = tiny_config(dir);
  const auto yaml = (dir / "run.yaml").string();
  std::ofstream(yaml) << "# the options of tulip train, '_' or '-'\nconfig: " << cfg
                      << "\ncrop_width: 128\nbatch: 2\nepochs: 1\nlr: 3.0e-3\nwarmup-epochs: 0.5\n"
                         "workers: 1\nthreads: 1\nquiet: true\n";
  const auto log = (dir / "log.txt").string();
  ASSERT_EQ(run_tulip({"train", "--data", small_dataset(), "--out", (dir / "run").string(), "--run-config", yaml,
                       "--epochs", "2"},
                      log),
            0)
      << slurp(log);
  auto run = nlohmann::json::parse(slurp((dir / "run" / "run.json").string()));
  EXPECT_EQ(run["batch"], 2);
  EXPECT_DOUBLE_EQ(run["lr"].get<double>(), 3e-3);
  EXPECT_EQ(run["crop_width"], 128);
  EXPECT_EQ(run["epochs"], 2);  // the command line wins over the file
  EXPECT_EQ(log_lines(dir / "run", "epoch").size(), 2u);
  std::ofstream(yaml) << "batch: [2\n";
  EXPECT_NE(run_tulip({"train", "--data", small_dataset(), "--out", (dir / "run2").string(), "--run-config", yaml}, log), 0);
  EXPECT_NE(slurp(log).find("run.yaml"), std::string::npos) << slurp(log);
  EXPECT_FALSE(fs::exists(dir / "run2" / "last.pth"));
}

TEST(Train, ValidationMaeBeatsBilinear) {
  // The demo's recipe, shortened (1600 steps, ~3.5 min here): a narrow TULIP
  // on 256-column crops of a small simulated KITTI set, then the same weights
  // on whole held-out scans. MAE over the pixels with a true return (valid
  // protocol); the official MAE, which also counts no-return pixels, needs
  // longer training to pass bilinear (the demo prints both).
  auto dir = scratch("beats");
  DatasetSpec spec;
  spec.out_dir = (dir / "data").string();
  spec.profile = builtin_profile("kitti");
  spec.scene = default_scene_config(spec.profile);
  spec.train = 160;
  spec.val = 4;
  spec.seed = 21;
  simulate_dataset(spec);
  auto net_config = [&](int64_t w) {
    ModelConfig c = preset("tulip_base", {16, w}, {64, w});
    c.embed_dim = 16;
    c.num_heads = {1, 2, 4, 8};
    c.drop_path_rate = 0;
    const std::string p = (dir / ("net" + std::to_string(w) + ".json")).string();
    write_atomic(p, config_to_json(c).dump(1));
    return p;
  };
  const auto log = (dir / "log.txt").string();
  ASSERT_EQ(run_tulip({"train", "--data", spec.out_dir, "--profile", "kitti", "--config", net_config(256), "--out",
                       (dir / "run").string(), "--crop-width", "256", "--batch", "4", "--lr", "4e-3", "--epochs",
                       TULIP_BEATS_EPOCHS, "--warmup-epochs", "1", "--eval-every", "0", "--save-every", "0",
                       "--workers", "1", "--threads", "2", "--quiet"},
                      log),
            0)
      << slurp(log);
  EvalOptions e;
  e.data = spec.out_dir;
  e.model.profile = "kitti";
  e.protocol = Protocol::Valid;
  e.methods = {"tulip", "bilinear"};
  e.model.checkpoint = (dir / "run" / "last.pth").string();
  e.model.config = net_config(1024);
  EvalResult r = evaluate_split(e);
  const double tulip = find_stat(r.summaries[0].all, "mae_m").mean, bilinear = find_stat(r.summaries[1].all, "mae_m").mean;
  std::printf("validation MAE (valid protocol): tulip %.3f m, bilinear %.3f m\n", tulip, bilinear);
  EXPECT_LT(tulip, bilinear);
  fs::remove_all(dir);
}

TEST(Train, ResumeEqualsUninterrupted) {
  auto dir = scratch("resume");
  const std::string cfg = tiny_config(dir, /*drop_path=*/0.1);  // drop path: the RNG must resume too
  auto full = base_args(cfg, dir / "full");
  full.insert(full.end(), {"--epochs", "3", "--eval-every", "0"});
  ASSERT_EQ(run_tulip(full, (dir / "a.txt").string()), 0) << slurp((dir / "a.txt").string());

  // Stop mid-epoch (4 steps per epoch), then resume; with progress on, into a file.
  auto part = base_args(cfg, dir / "part");
  part.erase(std::find(part.begin(), part.end(), "--quiet"));
  part.insert(part.end(), {"--epochs", "3", "--eval-every", "0", "--max-steps", "6"});
  ASSERT_EQ(run_tulip(part, (dir / "b.txt").string()), 0) << slurp((dir / "b.txt").string());
  auto resumed = base_args(cfg, dir / "part");
  resumed.insert(resumed.end(), {"--epochs", "3", "--eval-every", "0", "--resume", (dir / "part").string()});
  ASSERT_EQ(run_tulip(resumed, (dir / "c.txt").string()), 0) << slurp((dir / "c.txt").string());

  EXPECT_EQ(max_diff(weights(dir / "full" / "last.pth"), weights(dir / "part" / "last.pth")), 0.0);

  // Not a terminal: whole lines, no carriage returns.
  const std::string out = slurp((dir / "b.txt").string());
  EXPECT_NE(out.find("epoch 2/3  step"), std::string::npos) << out;
  EXPECT_EQ(out.find('\r'), std::string::npos) << out;
  // The run stopped mid-epoch reports the loss of the steps it ran, not 0.
  const size_t arrow = out.find("-> ");
  ASSERT_NE(arrow, std::string::npos) << out;
  EXPECT_GT(std::stod(out.substr(arrow + 3)), 0.0) << out;
  // The resume is marked in the log, before the step records it repeats.
  const auto resumes = log_lines(dir / "part", "resume");
  ASSERT_EQ(resumes.size(), 1u);
  EXPECT_EQ(resumes[0]["global_step"], 6);
  EXPECT_EQ(resumes[0]["epoch"], 1);
  EXPECT_EQ(resumes[0]["step"], 2);
}

TEST(Train, TwoRanksEqualOneRankWithTwiceTheBatch) {
  auto dir = scratch("ddp");
  const std::string cfg = tiny_config(dir);
  auto one = base_args(cfg, dir / "one");
  one[std::find(one.begin(), one.end(), "--batch") - one.begin() + 1] = "4";
  one.insert(one.end(), {"--epochs", "2", "--eval-every", "0"});
  ASSERT_EQ(run_tulip(one, (dir / "a.txt").string()), 0) << slurp((dir / "a.txt").string());
  auto two = base_args(cfg, dir / "two");
  two.insert(two.end(), {"--epochs", "2", "--eval-every", "0", "--nproc", "2"});
  ASSERT_EQ(run_tulip(two, (dir / "b.txt").string()), 0) << slurp((dir / "b.txt").string());
  EXPECT_LE(max_diff(weights(dir / "one" / "last.pth"), weights(dir / "two" / "last.pth")), 1e-5);
}

TEST(Train, SigintFinishesTheStepSavesAndExitsZero) {
  auto dir = scratch("sigint");
  auto args = base_args(tiny_config(dir), dir / "run");
  args.insert(args.end(), {"--epochs", "1000", "--eval-every", "0", "--save-every", "0"});
  pid_t pid = spawn_tulip(args, (dir / "log.txt").string());
  for (int i = 0; i < 600 && log_lines(dir / "run", "step").size() < 3; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  ASSERT_GE(log_lines(dir / "run", "step").size(), 3u);
  ::kill(pid, SIGINT);
  EXPECT_EQ(wait_exit(pid), 0) << slurp((dir / "log.txt").string());
  Checkpoint ck = read_checkpoint((dir / "run" / "last.pth").string());
  ASSERT_TRUE(ck.get("tulip_train"));
  EXPECT_GE(ck.get("tulip_train")->get("global_step")->i, 3);
}

TEST(Train, SigkillWhileSavingLeavesALoadableCheckpoint) {
  auto dir = scratch("sigkill");
  auto args = base_args(tiny_config(dir), dir / "run");
  args.insert(args.end(), {"--epochs", "1000", "--eval-every", "0", "--save-every", "1"});
  pid_t pid = spawn_tulip(args, (dir / "log.txt").string());
  const fs::path last = dir / "run" / "last.pth";
  for (int i = 0; i < 600 && !fs::exists(last); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  ASSERT_TRUE(fs::exists(last));
  // Kill as soon as the next save starts (a temporary file appears).
  bool saw_tmp = false;
  for (int i = 0; i < 20000 && !saw_tmp; ++i) {
    for (auto& e : fs::directory_iterator(dir / "run"))
      if (e.path().filename().string().find(".tmp-") != std::string::npos) saw_tmp = true;
    if (!saw_tmp) std::this_thread::sleep_for(std::chrono::microseconds(500));
  }
  ::kill(pid, SIGKILL);
  wait_exit(pid);
  EXPECT_TRUE(saw_tmp);
  EXPECT_NO_THROW(read_checkpoint(last.string()));
}

namespace {
int64_t global_step(const fs::path& ck) { return read_checkpoint(ck.string()).get("tulip_train")->get("global_step")->i; }

bool has_temporary(const fs::path& dir) {
  for (auto& e : fs::directory_iterator(dir))
    if (e.path().filename().string().find(".tmp-") != std::string::npos) return true;
  return false;
}
}  // namespace

// SIGKILL at 20 moments of a run that saves after every 4-step epoch: after
// each kill last.pth loads, and the next run resumes from it.
TEST(Train, SigkillAtTwentyMomentsAlwaysLeavesAResumableCheckpoint) {
  auto dir = scratch("kill20");
  auto args = base_args(tiny_config(dir), dir / "run");
  args.insert(args.end(), {"--epochs", "100000", "--eval-every", "0", "--save-every", "1", "--keep", "2"});
  const fs::path last = dir / "run" / "last.pth";
  std::mt19937 rng(20);
  std::uniform_int_distribution<int> wait_ms(300, 3000);
  int64_t step = 0;
  int during_write = 0;
  for (int k = 0; k < 20; ++k) {
    auto a = args;
    if (fs::exists(last)) a.insert(a.end(), {"--resume", (dir / "run").string()});
    pid_t pid = spawn_tulip(a, (dir / ("log" + std::to_string(k) + ".txt")).string());
    std::this_thread::sleep_for(std::chrono::milliseconds(wait_ms(rng)));
    ::kill(pid, SIGKILL);
    wait_exit(pid);
    if (!fs::exists(last)) continue;  // killed before the first save
    during_write += has_temporary(dir / "run");
    int64_t now = -1;
    EXPECT_NO_THROW(now = global_step(last)) << "kill " << k;
    EXPECT_GE(now, step) << "kill " << k << ": the checkpoint went backwards";
    step = std::max(step, now);
  }
  std::printf("20 kills: last.pth at global step %lld, %d kills left a temporary file (mid-write)\n",
              (long long)step, during_write);
  ASSERT_GT(step, 0) << "no kill came after the first save";
  // A final resume continues from the last kept step and finishes its steps,
  // removing what killed writes left (one planted for certain).
  { std::ofstream((dir / "run" / ("last.pth.tmp-" + std::to_string(gone_pid()) + "-0")).string()) << "half"; }
  auto a = args;
  a.insert(a.end(), {"--resume", (dir / "run").string(), "--max-steps", std::to_string(step + 3)});
  ASSERT_EQ(run_tulip(a, (dir / "final.txt").string()), 0) << slurp((dir / "final.txt").string());
  EXPECT_EQ(global_step(last), step + 3);
  EXPECT_FALSE(has_temporary(dir / "run"));
}

// A run whose disk fills up stops with a clear error naming the file, and
// the checkpoint it had stays whole. As root the disk is a small tmpfs
// filled to the brim; otherwise a file size limit makes the writes fail.
TEST(Train, FullDiskStopsWithAClearErrorAndKeepsTheCheckpoint) {
  auto dir = scratch("fulldisk");
  const fs::path disk = dir / "disk";
  fs::create_directories(disk);
  const bool root = ::geteuid() == 0;
  if (root) {
    ASSERT_EQ(std::system(("mount -t tmpfs -o size=8m tmpfs " + disk.string()).c_str()), 0);
  }
  struct Unmount {
    fs::path p;
    bool on;
    ~Unmount() {
      if (on) (void)!std::system(("umount " + p.string()).c_str());
    }
  } unmount{disk, root};
  auto args = base_args(tiny_config(dir), disk / "run");
  args.insert(args.end(), {"--epochs", "1", "--eval-every", "0"});
  ASSERT_EQ(run_tulip(args, (dir / "a.txt").string()), 0) << slurp((dir / "a.txt").string());
  const fs::path last = disk / "run" / "last.pth";
  const int64_t step = global_step(last);
  const std::string before = read_file(last.string());

  args[std::find(args.begin(), args.end(), "--epochs") - args.begin() + 1] = "3";
  args.insert(args.end(), {"--resume", (disk / "run").string()});
  struct rlimit old {};
  if (root) {
    // Room for the run's small files, not for another checkpoint.
    struct statvfs st {};
    ASSERT_EQ(::statvfs(disk.c_str(), &st), 0);
    const uint64_t free_bytes = uint64_t(st.f_bavail) * st.f_frsize;
    ASSERT_GT(free_bytes, before.size());
    std::ofstream(disk / "filler", std::ios::binary) << std::string(free_bytes - before.size() / 2, 'x');
  } else {
    ::getrlimit(RLIMIT_FSIZE, &old);
    struct rlimit small = old;
    small.rlim_cur = before.size() / 2;
    std::signal(SIGXFSZ, SIG_IGN);  // inherited: writes fail with EFBIG instead of a signal
    ::setrlimit(RLIMIT_FSIZE, &small);
  }
  const int code = run_tulip(args, (dir / "b.txt").string());
  if (!root) ::setrlimit(RLIMIT_FSIZE, &old);
  const std::string out = slurp((dir / "b.txt").string());
  EXPECT_EQ(code, 1) << out;
  EXPECT_NE(out.find("write failed"), std::string::npos) << out;
  EXPECT_NE(out.find(".pth"), std::string::npos) << out;  // names the file
  EXPECT_EQ(read_file(last.string()), before) << "the previous checkpoint changed";
  EXPECT_EQ(global_step(last), step);
  EXPECT_FALSE(has_temporary(disk / "run")) << "a temporary file was left behind";
}

namespace {
// The tiny network on the small dataset, 128-column crops, no validation or
// epoch checkpoints: a fast in-process run.
TrainOptions tiny_run(const fs::path& dir) {
  TrainOptions o;
  o.data = small_dataset();
  o.out = (dir / "run").string();
  o.profile = builtin_profile("kitti");
  o.model = load_config(tiny_config(dir));
  o.crop_width = 128;
  o.batch = 2;
  o.eval_every = 0;
  o.save_every = 0;
  o.workers = 1;
  o.quiet = true;
  return o;
}

TrainOptions budget_options(const fs::path& dir) {
  TrainOptions o = tiny_run(dir);
  o.lr = 2e-3;
  o.epochs = 100000;  // an upper bound only
  o.budget_minutes = 0.04;
  o.warmup_minutes = 0.004;
  o.threads = 1;
  return o;
}
}  // namespace

TEST(Train, ResultGivesTheStepTimeAfterTheFirst20Steps) {
  // What `tulip train` and the demo report as the time of a step.
  auto dir = scratch("steptime");
  TrainOptions o = tiny_run(dir);
  o.epochs = 20;
  Distributed single(DistEnv{}, torch::kCPU);
  o.max_steps = 15;
  o.threads = 1;
  torch::set_num_threads(2);
  EXPECT_EQ(train(o, single).step_seconds, 0.0) << "fewer than 20 steps: nothing timed";
  EXPECT_EQ(torch::get_num_threads(), 2) << "train() gives the caller's thread count back";
  o.threads = 0;
  fs::remove_all(dir / "run");
  o.max_steps = 40;
  const auto t0 = std::chrono::steady_clock::now();
  const TrainResult r = train(o, single);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(r.steps, 40);
  EXPECT_GT(r.step_seconds, 0.0);
  EXPECT_LT(r.step_seconds * 20, wall) << "20 timed steps cannot take longer than the whole run";
}

TEST(Train, TimeBudgetRunsTheCosineOverTrainedTimeAndEnds) {
  auto dir = scratch("budget");
  const TrainOptions o = budget_options(dir);
  Distributed single(DistEnv{}, torch::kCPU);
  const TrainResult r = train(o, single);
  EXPECT_TRUE(r.finished);
  EXPECT_FALSE(r.interrupted);
  EXPECT_GE(r.train_seconds, o.budget_minutes * 60);
  EXPECT_LT(r.train_seconds, o.budget_minutes * 60 + 2.0) << "it must stop at the first step past the budget";
  const auto steps = log_lines(dir / "run", "step");
  ASSERT_GT(steps.size(), 10u);
  const LrSchedule s{o.lr, o.min_lr, o.warmup_minutes, o.budget_minutes};
  double peak = 0;
  for (auto& j : steps) {
    EXPECT_NEAR(j["lr"].get<double>(), s.at(j["train_seconds"].get<double>() / 60), 1e-12);
    peak = std::max(peak, j["lr"].get<double>());
  }
  EXPECT_LT(steps.front()["lr"].get<double>(), 0.5 * o.lr) << "warmup starts low";
  EXPECT_GT(peak, 0.9 * o.lr);
  EXPECT_LT(steps.back()["lr"].get<double>(), 0.05 * o.lr) << "the cosine has reached its end";
  Checkpoint ck = read_checkpoint((dir / "run" / "last.pth").string());
  EXPECT_TRUE(ck.get("tulip_train")->get("finished")->b);
  EXPECT_EQ(ck.get("tulip_train")->get("step_in_epoch")->i, 0) << "the budget closes the epoch";
  fs::remove_all(dir);
}

TEST(Train, TimeBudgetResumesWithTheTimeLeft) {
  auto dir = scratch("budget_resume");
  TrainOptions o = budget_options(dir);
  Distributed single(DistEnv{}, torch::kCPU);
  o.max_steps = 7;  // an interruption mid-budget
  const TrainResult a = train(o, single);
  EXPECT_FALSE(a.finished);
  ASSERT_GT(a.train_seconds, 0.0);
  ASSERT_LT(a.train_seconds, o.budget_minutes * 60);
  const size_t steps_a = log_lines(dir / "run", "step").size();

  o.max_steps = 0;
  o.resume = (dir / "run").string();
  const TrainResult b = train(o, single);
  EXPECT_TRUE(b.finished);
  EXPECT_GE(b.train_seconds, o.budget_minutes * 60);
  const auto steps = log_lines(dir / "run", "step");
  ASSERT_GT(steps.size(), steps_a);
  EXPECT_DOUBLE_EQ(steps[steps_a]["train_seconds"].get<double>(), a.train_seconds)
      << "the clock continues where the interrupted run stopped";

  // A finished run trains no further.
  const TrainResult c = train(o, single);
  EXPECT_TRUE(c.finished);
  EXPECT_EQ(c.steps, b.steps);
  EXPECT_EQ(log_lines(dir / "run", "step").size(), steps.size());
  fs::remove_all(dir);
}

TEST(Train, MaxMinutesStopsAfterThatMuchTrainingAndResumes) {
  // The wall-time limit of a job slot: the run saves and stops; the clock
  // starts with the first step, so the setup does not eat into it.
  auto dir = scratch("max_minutes");
  TrainOptions o = tiny_run(dir);
  o.epochs = 100000;
  o.max_minutes = 0.02;
  o.threads = 1;
  Distributed single(DistEnv{}, torch::kCPU);
  const TrainResult a = train(o, single);
  EXPECT_FALSE(a.finished);
  EXPECT_GE(a.train_seconds, 0.5 * o.max_minutes * 60) << "epoch ends (loader, checkpoint) are not training time";
  EXPECT_LT(a.train_seconds, o.max_minutes * 60 + 2.0) << "it must stop at the first step past the limit";
  Checkpoint ck = read_checkpoint((dir / "run" / "last.pth").string());
  EXPECT_EQ(ck.get("tulip_train")->get("global_step")->i, a.steps);
  EXPECT_FALSE(ck.get("tulip_train")->get("finished")->b);

  o.resume = (dir / "run").string();
  const TrainResult b = train(o, single);
  EXPECT_FALSE(b.finished);
  EXPECT_GT(b.steps, a.steps) << "the resumed run trains on with a limit of its own";
  fs::remove_all(dir);
}

TEST(Train, InitStartsFromTheCheckpointsWeightsWithAFreshSchedule) {
  auto dir = scratch("init");
  for (const char* sub : {"a", "b"}) fs::create_directories(dir / sub);
  TrainOptions a = tiny_run(dir / "a");
  a.max_steps = 30;
  a.lr = 2e-3;
  a.warmup_epochs = 0;
  Distributed single(DistEnv{}, torch::kCPU);
  train(a, single);
  const fs::path from = dir / "a" / "run" / "last.pth";

  TrainOptions b = tiny_run(dir / "b");
  b.seed = a.seed + 17;  // another random start, which the weights must replace
  b.init = from.string();
  b.lr = 1e-12;          // a step that cannot move the weights measurably
  b.warmup_epochs = 0;
  b.max_steps = 1;
  train(b, single);
  const fs::path fine = dir / "b" / "run" / "last.pth";
  EXPECT_LT(max_diff(weights(from), weights(fine)), 1e-6);
  EXPECT_EQ(log_lines(dir / "b" / "run", "step").size(), 1u) << "a new schedule, not the old run's steps";
  EXPECT_EQ(read_checkpoint(fine.string()).get("epoch")->i, 0);

  // Without init the same seed starts elsewhere.
  TrainOptions c = b;
  c.init.clear();
  c.out = (dir / "c" / "run").string();
  train(c, single);
  EXPECT_GT(max_diff(weights(from), weights(dir / "c" / "run" / "last.pth")), 1e-3);

  // A checkpoint of another architecture: one error listing the mismatches.
  TrainOptions d = b;
  d.out = (dir / "d" / "run").string();
  d.model.tulip.embed_dim = 16;
  try {
    train(d, single);
    FAIL() << "no error";
  } catch (const DataError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(from.string()), std::string::npos) << m;
    EXPECT_NE(m.find("shape of"), std::string::npos) << m;
  }
  EXPECT_FALSE(fs::exists(dir / "d" / "run" / "last.pth"));
  fs::remove_all(dir);
}

TEST(Train, CliInitTakesTheCheckpointsArchitecture) {
  auto dir = scratch("init_cli");
  auto args = base_args(tiny_config(dir), dir / "a");
  args.insert(args.end(), {"--max-steps", "3", "--eval-every", "0"});
  ASSERT_EQ(run_tulip(args, (dir / "a.txt").string()), 0) << slurp((dir / "a.txt").string());
  // No --config: the architecture comes from --init.
  std::vector<std::string> fine = {"train", "--data", small_dataset(), "--profile", "kitti", "--init",
                                   (dir / "a" / "last.pth").string(), "--out", (dir / "b").string(),
                                   "--crop-width", "128", "--batch", "2", "--max-steps", "2", "--eval-every", "0",
                                   "--workers", "1", "--threads", "1", "--quiet"};
  ASSERT_EQ(run_tulip(fine, (dir / "b.txt").string()), 0) << slurp((dir / "b.txt").string());
  const auto run = nlohmann::json::parse(slurp((dir / "b" / "run.json").string()));
  EXPECT_EQ(run["model_config"]["embed_dim"], 8);
  EXPECT_EQ(run["init"], (dir / "a" / "last.pth").string());
  // Trained on 128-column crops, the checkpoint runs on whole 1024-column scans.
  UpsamplerOptions uo;
  uo.checkpoint = (dir / "b" / "last.pth").string();
  Upsampler up(uo);
  EXPECT_EQ(up.high_profile().cols, 1024);
  EXPECT_EQ(up.net()->input_size()[1], 1024);
  EXPECT_TRUE(trained_on_crops(read_checkpoint(uo.checkpoint)));
  // A network saved at its own width is not widened.
  save_checkpoint((dir / "narrow.pth").string(), *make_tulip(load_config(tiny_config(dir)), 1));
  uo.checkpoint = (dir / "narrow.pth").string();
  EXPECT_THROW(Upsampler{uo}, DataError);
  // A mismatching override is refused with the differences, exit 1.
  fine.insert(fine.end(), {"--embed-dim", "16"});
  fine[8] = (dir / "c").string();
  EXPECT_EQ(run_tulip(fine, (dir / "c.txt").string()), 1) << slurp((dir / "c.txt").string());
  EXPECT_NE(slurp((dir / "c.txt").string()).find("shape of"), std::string::npos);
  fs::remove_all(dir);
}

namespace {

std::vector<std::string> baseline_args(const std::string& model, const fs::path& out) {
  return {"train", "--model", model, "--data", small_dataset(), "--profile", "kitti", "--out", out.string(),
          "--crop-width", "128", "--batch", "2", "--epochs", "1", "--eval-every", "0", "--workers", "1",
          "--threads", "2", "--seed", "5", "--quiet"};
}

}  // namespace

// LiDAR-SR and ILN go through the same commands as TULIP: train, an exact
// resume, a checkpoint that names its kind, and eval / upsample on whole scans.
TEST(Train, BaselinesTrainResumeAndEvaluateLikeTulip) {
  for (const std::string model : {"lidarsr", "iln"}) {
    auto dir = scratch("baseline_" + model);
    ASSERT_EQ(run_tulip(baseline_args(model, dir / "full"), (dir / "a.txt").string()), 0)
        << slurp((dir / "a.txt").string());
    auto part = baseline_args(model, dir / "part");
    part.insert(part.end(), {"--max-steps", "2"});
    ASSERT_EQ(run_tulip(part, (dir / "b.txt").string()), 0) << slurp((dir / "b.txt").string());
    // No --model: a resumed run is the kind it was.
    auto resumed = baseline_args(model, dir / "part");
    resumed.erase(resumed.begin() + 1, resumed.begin() + 3);
    resumed.insert(resumed.end(), {"--resume", (dir / "part").string()});
    ASSERT_EQ(run_tulip(resumed, (dir / "c.txt").string()), 0) << slurp((dir / "c.txt").string());
    EXPECT_EQ(max_diff(weights(dir / "full" / "last.pth"), weights(dir / "part" / "last.pth")), 0.0) << model;

    const Checkpoint ck = read_checkpoint((dir / "full" / "last.pth").string());
    ASSERT_TRUE(ck.network.has_value());
    EXPECT_EQ(ck.network->name(), model);
    EXPECT_TRUE(trained_on_crops(ck));
    const auto run = nlohmann::json::parse(slurp((dir / "full" / "run.json").string()));
    EXPECT_EQ(run["model"], model);
    EXPECT_DOUBLE_EQ(run["lr"].get<double>(), 1e-4);  // the authors' Adam settings
    EXPECT_DOUBLE_EQ(run["weight_decay"].get<double>(), 0.0);

    // Trained on 128-column crops, it evaluates whole scans, named by its kind.
    EvalOptions e;
    e.data = small_dataset();
    e.frames = 1;
    e.model.checkpoint = (dir / "full" / "last.pth").string();
    const EvalResult r = evaluate_split(e);
    ASSERT_EQ(r.methods.front(), model);
    EXPECT_EQ(r.profile.cols, 1024);
    EXPECT_GT(find_stat(r.summaries[0].all, "iou").mean, 0.0);
    e.methods = {"tulip"};
    EXPECT_THROW(evaluate_split(e), UsageError);

    // MC dropout samples its dropout layers.
    UpsamplerOptions uo;
    uo.checkpoint = e.model.checkpoint;
    uo.mc_passes = 2;
    Upsampler up(uo);
    Image in = up.network_input(up.low_image(read_range_image(small_dataset() + "/val/00000000.npy")));
    const Prediction p = up.predict({in})[0];
    EXPECT_GT(*std::max_element(p.sigma.data.begin(), p.sigma.data.end()), 0.f) << model;
    uo.rows = 128;
    if (model == "iln") {
      // ILN answers other sizes; kitti has no 128-row profile, so the error is the profile's.
      EXPECT_THROW(Upsampler{uo}, std::exception);
      // An output width asked for: the crop-trained network reads the scan at that width.
      uo.rows = 0;
      uo.cols = 1024;
      Upsampler wide(uo);
      EXPECT_EQ(wide.net()->input_size(), (Size2{16, 1024}));
      EXPECT_EQ(wide.net()->output_size(), (Size2{64, 1024}));
    } else {
      try {
        Upsampler{uo};
        ADD_FAILURE() << "lidarsr took another output size";
      } catch (const UsageError& err) {
        EXPECT_NE(std::string(err.what()).find("only ILN"), std::string::npos) << err.what();
      }
    }
    // TULIP's architecture options do not apply to the baselines.
    auto wrong = baseline_args(model, dir / "wrong");
    wrong.insert(wrong.end(), {"--preset", "tulip_large"});
    EXPECT_EQ(run_tulip(wrong, (dir / "d.txt").string()), 2);  // a usage error
    EXPECT_NE(slurp((dir / "d.txt").string()).find("are TULIP's"), std::string::npos) << slurp((dir / "d.txt").string());
    fs::remove_all(dir);
  }
}
