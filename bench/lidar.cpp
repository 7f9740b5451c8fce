// `tulip bench lidar`: projection / unprojection throughput (points/s) on a
// 120k-point scan, one thread and all threads (independent scans per thread).
#include <time.h>

#include <atomic>
#include <functional>
#include <mutex>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <thread>

#include "apps/tulip/bench.h"
#include "lidar/projection.h"
#include "lidar/scan_io.h"
#include "util/parallel_for.h"

namespace tulip::cli {
namespace bench_lidar {  // named per file: the CLI is a unity build

// An HDL-64E-like scan: elevations in the KITTI field of view, ranges 2-80 m.
PointCloud synthetic_scan(size_t n) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> el(-24.8f, 2.f), az(-180.f, 180.f), r(2.f, 80.f), in(0.f, 1.f);
  PointCloud c;
  c.points.resize(n);
  for (Point& p : c.points) {
    const float e = el(rng) * 3.14159265f / 180.f, a = az(rng) * 3.14159265f / 180.f, d = r(rng);
    p = {std::sin(a) * std::cos(e) * d, std::cos(a) * std::cos(e) * d, std::sin(e) * d, in(rng)};
  }
  return c;
}

double thread_cpu_seconds() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

struct Rate {
  double wall = 0, per_cpu = 0;  // points per wall second (all threads), per CPU second of one thread
};

// Runs `once` (returning points handled) on `threads` threads for ~`seconds`.
// The CPU-time figure is what one core sustains, whatever else the machine runs.
template <class F>
Rate throughput(int threads, double seconds, F once) {
  std::atomic<size_t> points{0};
  std::mutex mu;
  double cpu = 0;
  const auto t0 = std::chrono::steady_clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
  parallel_for_each(size_t(threads), threads, [&](size_t) {
    const double c0 = thread_cpu_seconds();
    size_t local = 0;
    do local += once();
    while (elapsed() < seconds);
    points += local;
    std::lock_guard<std::mutex> lock(mu);
    cpu += thread_cpu_seconds() - c0;
  });
  return {double(points) / elapsed(), cpu > 0 ? double(points) / cpu : 0.0};
}

int run_bench(const std::string& scan_path, double seconds, int threads) {
  const PointCloud scan = scan_path.empty() ? synthetic_scan(120000) : read_scan(scan_path);
  const SensorProfile kitti = builtin_profile("kitti"), durlar = builtin_profile("durlar");
  const RangeImage img = project(scan, kitti);
  PointCloud ouster = unproject(RangeImage(durlar.rows, durlar.cols), durlar);  // staggered-size scan
  for (size_t i = 0; i < ouster.size(); ++i) ouster.points[i].x += 5.f + float(i % 50);
  project(ouster, durlar);  // build the beam tables outside the timing
  std::vector<float> normalized(img.range);
  for (float& v : normalized) v /= kitti.max_range;

  struct Case {
    const char* name;
    std::function<size_t()> once;
  } cases[] = {
      {"project kitti (raw .bin rule)", [&] { return project(scan, kitti).size() ? scan.size() : 0; }},
      {"project durlar (staggered)", [&] { return project(ouster, durlar).size() ? ouster.size() : 0; }},
      {"unproject kitti", [&] { return unproject(img, kitti).size(); }},
      {"unproject_normalized kitti", [&] { return unproject_normalized(normalized.data(), kitti).size() / 3; }},
  };
  std::printf("lidar: %zu-point scan%s, %d threads available\n", scan.size(),
              scan_path.empty() ? " (synthetic HDL-64E)" : "", threads);
  for (auto& c : cases) {
    const Rate one = throughput(1, seconds, c.once);
    const Rate all = threads > 1 ? throughput(threads, seconds, c.once) : one;
    std::printf("  %-28s 1 thread %7.2f M/s (%7.2f M per CPU-s)   %d threads %7.2f M/s\n", c.name, one.wall / 1e6,
                one.per_cpu / 1e6, threads, all.wall / 1e6);
  }
  std::printf("  target: projection >= 20 M points per CPU-second (one core)\n");
  return 0;
}

BenchRegistrar reg({"lidar", "projection / unprojection throughput (points/s) on a 120k-point scan",
                    [](CLI::App& app) {
                      auto scan = std::make_shared<std::string>();
                      auto seconds = std::make_shared<double>(0.5);
                      auto threads = std::make_shared<int>(resolve_threads(0));
                      app.add_option("--scan", *scan, "time this scan file instead of a synthetic one");
                      app.add_option("--seconds", *seconds, "time per measurement (default 0.5)");
                      app.add_option("--threads", *threads, "threads for the all-threads figure");
                      return [=] { return run_bench(*scan, *seconds, *threads); };
                    }});

}  // namespace bench_lidar
}  // namespace tulip::cli
