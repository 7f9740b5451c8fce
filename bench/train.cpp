// `tulip bench train`: one training step (forward, backward, AdamW) of
// tulip_base at 16x1024 -> 64x1024 and the demo's small network.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <vector>

#include "apps/tulip/bench.h"
#include "model/config.h"
#include "model/device.h"
#include "model/tulip.h"

namespace tulip::cli {
namespace {

struct StepTimes {
  double median = 0, min = 0;
};

StepTimes time_steps(const ModelConfig& cfg, int batch, int repeat, const torch::Device& device) {
  TulipNet net = make_tulip(cfg, 0);
  net->to(device);
  net->train();
  torch::optim::AdamW optim(net->parameters(), torch::optim::AdamWOptions(5e-4).betas({0.9, 0.95}));
  auto opts = torch::TensorOptions().device(device);
  auto x = torch::rand({batch, 1, cfg.img_size[0], cfg.img_size[1]}, opts);
  auto y = torch::rand({batch, 1, cfg.target_img_size[0], cfg.target_img_size[1]}, opts);
  std::vector<double> t;
  for (int i = 0; i < repeat + 1; ++i) {
    auto t0 = std::chrono::steady_clock::now();
    optim.zero_grad();
    mean_abs_error(net->forward(x), y).backward();
    optim.step();
    if (device.is_cuda()) torch::cuda::synchronize();
    if (i > 0) t.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  std::sort(t.begin(), t.end());
  return {t[t.size() / 2], t.front()};
}

BenchRegistrar reg({"train", "Training step time: tulip_base 16x1024->64x1024 and the demo network",
                    [](CLI::App& app) {
                      auto batch = std::make_shared<int>(8);
                      auto repeat = std::make_shared<int>(3);
                      auto device = std::make_shared<std::string>("cpu");
                      auto skip_base = std::make_shared<bool>(false);
                      app.add_option("--batch", *batch, "Batch of the tulip_base step")->capture_default_str();
                      app.add_option("--repeat", *repeat, "Timed steps after one warm-up")->capture_default_str();
                      app.add_option("--device", *device)->capture_default_str();
                      app.add_flag("--demo-only", *skip_base, "Only the demo network");
                      return std::function<int()>([=] {
                        const torch::Device d = parse_device(*device);
                        if (!*skip_base) {
                          ModelConfig base = preset("tulip_base", {16, 1024}, {64, 1024});
                          StepTimes s = time_steps(base, *batch, *repeat, d);
                          std::printf("train tulip_base 16x1024->64x1024 batch %d on %s: median %.2f s/step (min "
                                      "%.2f), %.2f samples/s, %d threads\n",
                                      *batch, device->c_str(), s.median, s.min, *batch / s.median,
                                      torch::get_num_threads());
                        }
                        ModelConfig demo = preset("tulip_base", {16, 1024}, {64, 1024});
                        demo.embed_dim = 16;
                        demo.num_heads = {1, 2, 4, 8};
                        StepTimes s = time_steps(demo, 4, *repeat, d);
                        std::printf("train demo network (C=16) batch 4 on %s: median %.3f s/step, %.1f samples/s\n",
                                    device->c_str(), s.median, 4 / s.median);
                        return 0;
                      });
                    }});

}  // namespace
}  // namespace tulip::cli
