// `tulip bench train`: one training step (forward, backward, AdamW) of
// tulip_base at 16x1024 -> 64x1024 and the demo's small network.
#include <torch/csrc/autograd/profiler_legacy.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "apps/tulip/bench.h"
#include "apps/tulip/demo_model.h"
#include "apps/tulip/options.h"
#include "model/config.h"
#include "model/device.h"
#include "model/small_matmul.h"
#include "model/tulip.h"
#include "train/autocast.h"
#include "train/flat_adamw.h"

namespace tulip::cli {
namespace bench_train {  // named per file: the CLI is a unity build

struct StepTimes {
  double median = 0, min = 0;
  double forward = 0, backward = 0, optimizer = 0;  // medians of each phase
};

double median_of(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

struct StepSetup {
  // The step as LibTorch alone would run it (its bmm, its per-parameter
  // AdamW), the baseline of tulip's kernels in the same run.
  bool libtorch_ops = false;
  bool amp = false;   // the trainer's autocast (bf16 on the CPU)
  std::string trace;  // Chrome trace of the timed steps
};

StepTimes time_steps(const ModelConfig& cfg, int batch, int repeat, const torch::Device& device,
                     const StepSetup& setup = {}) {
  const bool libtorch_ops = setup.libtorch_ops;
  set_small_matmul_enabled(!libtorch_ops);
  TulipNet net = make_tulip(cfg, 0);
  net->to(device);
  net->train();
  torch::optim::AdamW optim(net->parameters(), torch::optim::AdamWOptions(5e-4).betas({0.9, 0.95}));
  std::unique_ptr<FlatAdamW> flat;
  if (!libtorch_ops) flat = std::make_unique<FlatAdamW>(optim);  // as the trainer steps
  auto opts = torch::TensorOptions().device(device);
  auto x = torch::rand({batch, 1, cfg.img_size[0], cfg.img_size[1]}, opts);
  auto y = torch::rand({batch, 1, cfg.target_img_size[0], cfg.target_img_size[1]}, opts);
  std::vector<double> t, tf, tb, to;
  using Clock = std::chrono::steady_clock;
  auto mark = [&] {
    if (device.is_cuda()) torch::cuda::synchronize();
    return Clock::now();
  };
  auto secs = [](Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); };
  // Only the timed steps are traced: the warm-up allocates.
  std::unique_ptr<torch::autograd::profiler::RecordProfile> profile;
  for (int i = 0; i < repeat + 1; ++i) {
    if (i == 1 && !setup.trace.empty())
      profile = std::make_unique<torch::autograd::profiler::RecordProfile>(setup.trace);
    const auto t0 = mark();
    flat ? flat->zero_grad() : optim.zero_grad();
    torch::Tensor loss;
    {
      AutocastScope autocast(device, setup.amp);
      loss = mean_abs_error(net->forward(x).to(torch::kFloat32), y);
    }
    const auto t1 = mark();
    loss.backward();
    const auto t2 = mark();
    flat ? flat->step() : static_cast<void>(optim.step());
    const auto t3 = mark();
    if (i == 0) continue;
    t.push_back(secs(t0, t3));
    tf.push_back(secs(t0, t1));
    tb.push_back(secs(t1, t2));
    to.push_back(secs(t2, t3));
  }
  profile.reset();  // writes the trace
  set_small_matmul_enabled(true);
  return {median_of(t), *std::min_element(t.begin(), t.end()), median_of(tf), median_of(tb), median_of(to)};
}

void print_phases(const StepTimes& s) {
  std::printf("  forward %.4f s, backward %.4f s, AdamW %.4f s\n", s.forward, s.backward, s.optimizer);
}

// The other ways of running the same step, each against `base` (measured in
// this run): LibTorch's own kernels, and with --amp autocast; `digits` of
// the seconds.
void print_variants(const ModelConfig& cfg, int batch, int repeat, const torch::Device& d, bool amp,
                    const StepTimes& base, int digits) {
  StepSetup libtorch;
  libtorch.libtorch_ops = true;
  StepTimes l = time_steps(cfg, batch, repeat, d, libtorch);
  std::printf("  with LibTorch's bmm and AdamW: median %.*f s/step (tulip's kernels %.2fx)\n", digits, l.median,
              l.median / base.median);
  print_phases(l);
  if (!amp) return;
  StepSetup autocast;
  autocast.amp = true;
  StepTimes a = time_steps(cfg, batch, repeat, d, autocast);
  std::printf("  %s: median %.*f s/step (%.2fx the fp32 step's speed)\n",
              d.is_cuda() ? "fp16 autocast" : "bf16 autocast (--amp)", digits, a.median, base.median / a.median);
  print_phases(a);
}

void bench_base(int batch, int repeat, const torch::Device& d, bool amp) {
  ModelConfig base = preset("tulip_base", {16, 1024}, {64, 1024});
  StepTimes s = time_steps(base, batch, repeat, d);
  std::printf("train tulip_base 16x1024->64x1024 batch %d on %s: median %.2f s/step (min %.2f), %.2f samples/s, %d "
              "threads\n",
              batch, d.str().c_str(), s.median, s.min, batch / s.median, torch::get_num_threads());
  print_phases(s);
  print_variants(base, batch, repeat, d, amp, s, 2);
}

// The demo's network on its 256-column crops, as the demo trains it.
void bench_demo(int batch, int threads, int repeat, const torch::Device& d, bool amp, const std::string& trace) {
  const ModelConfig demo = demo_model(16, 256);
  const int caller_threads = torch::get_num_threads();
  if (threads > 0) torch::set_num_threads(threads);
  repeat = std::max(repeat, 20);
  StepSetup traced;
  traced.trace = trace;
  StepTimes s = time_steps(demo, batch, repeat, d, traced);
  std::printf("train demo network (C=16) on 256-column crops, batch %d, %d threads, on %s: median %.4f s/step (min "
              "%.4f), %.1f samples/s\n",
              batch, torch::get_num_threads(), d.str().c_str(), s.median, s.min, batch / s.median);
  print_phases(s);
  print_variants(demo, batch, repeat, d, amp, s, 4);
  torch::set_num_threads(caller_threads);
}

BenchRegistrar reg({"train", "Training step time: tulip_base 16x1024->64x1024 and the demo network",
                    [](CLI::App& app) {
                      auto batch = std::make_shared<int>(8);
                      auto repeat = std::make_shared<int>(3);
                      auto device = std::make_shared<std::string>("cpu");
                      auto skip_base = std::make_shared<bool>(false);
                      auto amp = std::make_shared<bool>(false);
                      auto trace = std::make_shared<std::string>();
                      auto demo_batch = std::make_shared<int>(1), demo_threads = std::make_shared<int>(1);
                      app.add_option("--batch", *batch, "Batch of the tulip_base step")->capture_default_str();
                      app.add_option("--repeat", *repeat, "Timed steps after one warm-up")->capture_default_str();
                      app.add_option("--device", *device)->capture_default_str();
                      app.add_flag("--demo-only", *skip_base, "Only the demo network");
                      app.add_flag("--amp", *amp, "Also the step under autocast (bf16 on the CPU), as train --amp");
                      app.add_option("--demo-batch", *demo_batch, "Batch of the demo network's step (the demo's)")
                          ->capture_default_str();
                      app.add_option("--demo-threads", *demo_threads, "Threads of the demo network's step (the demo's)")
                          ->capture_default_str();
                      app.add_option("--trace", *trace, "Chrome trace (chrome://tracing) of the demo network's timed steps");
                      return std::function<int()>([=] {
                        const torch::Device d = parse_device(*device);
                        if (*amp && d.is_cpu()) check_cpu_bf16();
                        if (!*skip_base) bench_base(*batch, *repeat, d, *amp);
                        bench_demo(*demo_batch, *demo_threads, *repeat, d, *amp, *trace);
                        return 0;
                      });
                    }});

}  // namespace bench_train
}  // namespace tulip::cli
