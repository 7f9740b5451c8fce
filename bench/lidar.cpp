// `tulip bench lidar`: projection / unprojection throughput (points/s) on a
// 120k-point scan, one thread and all threads (independent scans per thread).
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <thread>

#include "apps/tulip/bench.h"
#include "lidar/projection.h"
#include "lidar/scan_io.h"

namespace tulip::cli {
namespace {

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

// Runs `once` (returning points handled) on `threads` threads for ~`seconds`;
// returns points per second over all threads.
template <class F>
double throughput(int threads, double seconds, F once) {
  std::atomic<size_t> points{0};
  const auto t0 = std::chrono::steady_clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t)
    pool.emplace_back([&] {
      size_t local = 0;
      do local += once();
      while (elapsed() < seconds);
      points += local;
    });
  for (auto& t : pool) t.join();
  return double(points) / elapsed();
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
    const double one = throughput(1, seconds, c.once);
    const double all = threads > 1 ? throughput(threads, seconds, c.once) : one;
    std::printf("  %-30s 1 thread %7.2f M points/s   %d threads %7.2f M points/s\n", c.name, one / 1e6, threads,
                all / 1e6);
  }
  std::printf("  target: projection >= 20 M points/s per core\n");
  return 0;
}

BenchRegistrar reg({"lidar", "projection / unprojection throughput (points/s) on a 120k-point scan",
                    [](CLI::App& app) {
                      auto scan = std::make_shared<std::string>();
                      auto seconds = std::make_shared<double>(0.5);
                      auto threads = std::make_shared<int>(int(std::max(1u, std::thread::hardware_concurrency())));
                      app.add_option("--scan", *scan, "time this scan file instead of a synthetic one");
                      app.add_option("--seconds", *seconds, "time per measurement (default 0.5)");
                      app.add_option("--threads", *threads, "threads for the all-threads figure");
                      return [=] { return run_bench(*scan, *seconds, *threads); };
                    }});

}  // namespace
}  // namespace tulip::cli
