// `tulip bench metrics`: KD-tree chamfer distance and whole-frame metrics on
// a kitti-sized frame (64 x 1024 = 65,536 points per cloud), one core.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <random>

#include "apps/tulip/bench.h"
#include "eval/baselines.h"
#include "eval/metrics.h"
#include "eval/nearest.h"
#include "lidar/projection.h"

namespace tulip {
namespace bench_metrics {  // named per file: the CLI is a unity build

// A street-like normalized image: smooth walls and ground with noise and
// no-return gaps, so the clouds have the structure (and origin copies) of real ones.
std::vector<float> synthetic_frame(const SensorProfile& p, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> noise(0.f, 0.05f);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  std::vector<float> img(size_t(p.rows) * p.cols);
  for (int r = 0; r < p.rows; ++r)
    for (int c = 0; c < p.cols; ++c) {
      const float az = 6.2831853f * float(c) / float(p.cols);
      float range = 6.f + 30.f * float(r) / float(p.rows) + 8.f * std::sin(3.f * az) + noise(rng);
      if (u(rng) < 0.1f) range = 0.f;
      img[size_t(r) * p.cols + c] = std::clamp(range, 0.f, p.max_range) / p.max_range;
    }
  return img;
}

struct Timing {
  double wall_ms, cpu_ms;  // medians; cpu = this process's CPU time (single-threaded code: one core)
};

// CPU time is reported beside wall time because a loaded machine inflates the latter.
template <class F>
Timing median_ms(int repeat, F&& f) {
  std::vector<double> wall, cpu;
  for (int i = 0; i < repeat; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    const std::clock_t c0 = std::clock();
    f();
    cpu.push_back(1000.0 * double(std::clock() - c0) / CLOCKS_PER_SEC);
    wall.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  std::sort(wall.begin(), wall.end());
  std::sort(cpu.begin(), cpu.end());
  return {wall[wall.size() / 2], cpu[cpu.size() / 2]};
}

int run(int repeat) {
  const SensorProfile p = builtin_profile("kitti");
  const int f = 4;
  const std::vector<float> gt = synthetic_frame(p, 1);
  std::vector<float> low;
  for (int r = 0; r < p.rows; r += f) low.insert(low.end(), gt.begin() + size_t(r) * p.cols, gt.begin() + size_t(r + 1) * p.cols);
  const std::vector<float> pred = upsample_rows(low, p.rows / f, p.cols, f, Interp::Bilinear);
  const std::vector<float> a = unproject_normalized(gt.data(), p), b = unproject_normalized(pred.data(), p);
  const size_t n = a.size() / 3;
  Chamfer c;
  const Timing cd = median_ms(repeat, [&] { c = chamfer(a.data(), n, b.data(), n); });
  std::printf("metrics: chamfer distance of two %zu-point clouds (KD-tree, both directions): %.1f ms wall, "
              "%.1f ms CPU (median of %d; CD %.4f m^2)\n", n, cd.wall_ms, cd.cpu_ms, repeat, c.sq_m2);
  for (Protocol proto : {Protocol::Official, Protocol::Valid}) {
    FrameMetrics m;
    const Timing t = median_ms(repeat, [&] { m = evaluate_frame(gt.data(), pred.data(), p, f, proto); });
    std::printf("metrics: evaluate_frame %s, 64x1024 with 5 range bins: %.1f ms wall, %.1f ms CPU "
                "(median of %d; IoU %.4f)\n", protocol_name(proto), t.wall_ms, t.cpu_ms, repeat, m.all.iou);
  }
  return 0;
}

cli::BenchRegistrar reg({"metrics", "Chamfer distance (KD-tree) and frame metrics on 65k-point clouds",
                         [](CLI::App& app) -> std::function<int()> {
                           auto repeat = std::make_shared<int>(5);
                           app.add_option("--repeat", *repeat, "Timed repetitions (median reported)")
                               ->capture_default_str();
                           return [repeat] { return run(std::max(1, *repeat)); };
                         }});

}  // namespace bench_metrics
}  // namespace tulip
