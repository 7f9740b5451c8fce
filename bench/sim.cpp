// `tulip bench sim`: simulated scans per second (scene generation + ray
// casting), one thread and all threads, on fresh scenes of each profile.
#include <atomic>
#include <chrono>
#include <cstdio>
#include <thread>

#include "apps/tulip/bench.h"
#include "sim/dataset.h"
#include "util/parallel_for.h"

namespace tulip::cli {
namespace bench_sim {  // named per file: the CLI is a unity build

// Scans per second over `threads` workers, each simulating fresh scenes for ~`seconds`.
double scans_per_second(const RayTable& rays, const SceneConfig& scene, const SimConfig& sim, int threads,
                        double seconds, bool cast_only) {
  std::atomic<int> next{0}, done{0};
  const Scene fixed = make_scene(1, scene);
  const auto t0 = std::chrono::steady_clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
  parallel_for_each(size_t(threads), threads, [&](size_t) {
    SimConfig one = sim;
    one.threads = 1;
    do {
      const uint64_t seed = uint64_t(next++);
      if (cast_only) simulate_scan(fixed, rays, one, seed);
      else simulate_sample(rays, scene, sim, seed);
      ++done;
    } while (elapsed() < seconds);
  });
  return done / elapsed();
}

// Rays one scan casts: every laser firing for laser-table sensors, else one a pixel.
double rays_per_scan(const RayTable& t) {
  return t.lasers.empty() ? double(t.rays.size()) : double(t.lasers.lasers.size()) * t.lasers.firings;
}

int run_bench(const std::string& profile_name, double seconds, int threads) {
  std::printf("sim: %d threads available, %.1f s per figure\n", threads, seconds);
  for (const std::string& name : profile_name.empty() ? std::vector<std::string>{"kitti", "durlar"}
                                                      : std::vector<std::string>{profile_name}) {
    const SensorProfile p = resolve_profile(name);
    const RayTable rays = make_ray_table(p);
    const SceneConfig scene = default_scene_config(p);
    for (bool noisy : {true, false}) {
      const SimConfig sim = noisy ? SimConfig{} : SimConfig::noise_free();
      const double one = scans_per_second(rays, scene, sim, 1, seconds, false);
      const double all = threads > 1 ? scans_per_second(rays, scene, sim, threads, seconds, false) : one;
      const double cast = scans_per_second(rays, scene, sim, threads, seconds, true);
      std::printf("  %-7s %dx%d %-10s scene+scan: 1 thread %6.1f scans/s, %d threads %6.1f scans/s; "
                  "ray casting only %6.1f scans/s (%.1f M rays/s)\n",
                  p.name.c_str(), p.rows, p.cols, noisy ? "noisy" : "noise-free", one, threads, all, cast,
                  cast * rays_per_scan(rays) / 1e6);
    }
  }
  std::printf("  target: >= 50 scans/s for kitti 64x1024 on 2 cores\n");
  return 0;
}

BenchRegistrar reg({"sim", "LiDAR simulator throughput (scans/s) on fresh procedural scenes", [](CLI::App& app) {
                      auto profile = std::make_shared<std::string>();
                      auto seconds = std::make_shared<double>(1.0);
                      auto threads = std::make_shared<int>(resolve_threads(0));
                      app.add_option("--profile", *profile, "one profile (default: kitti and durlar)");
                      app.add_option("--seconds", *seconds, "time per figure (default 1)");
                      app.add_option("--threads", *threads, "threads for the all-threads figures");
                      return [=] { return run_bench(*profile, *seconds, *threads); };
                    }});

}  // namespace bench_sim
}  // namespace tulip::cli
