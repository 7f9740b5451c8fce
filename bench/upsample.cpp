// `tulip bench upsample`: whole scans through `tulip upsample`'s folder path,
// end to end (read .bin, project, network, unproject, write .ply) in frames/s,
// beside the network alone on the same frames: one frame after another, and
// with the stages overlapped (infer/upsample_stream.h). Simulated KITTI scans
// written to a scratch folder, so it needs no data.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include <torch/torch.h>

#include "apps/tulip/bench.h"
#include "apps/tulip/options.h"
#include "infer/upsample_stream.h"
#include "infer/upsampler.h"
#include "lidar/rings.h"
#include "lidar/scan_io.h"
#include "sim/dataset.h"
#include "sim/scene.h"
#include "sim/simulate.h"

namespace tulip::cli {
namespace bench_upsample {  // named per file: the CLI is a unity build

namespace fs = std::filesystem;

struct Options {
  std::string checkpoint, profile = "kitti";
  int frames = 20, batch = 1, threads = 2, rounds = 3;
  double sensor_hz = 10;
  Precision precision = Precision::automatic;
};

double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// Simulated scans of the profile as .bin files in `dir`: whole scans, or
// (every > 1) only every `every`-th ring, as a sensor with that many times
// fewer beams gives them. Rings come from the storage order, as the reader
// finds them.
std::vector<std::string> write_scans(const SensorProfile& p, int n, int every, const fs::path& dir) {
  const RayTable rays = make_ray_table(p);
  const SceneConfig scene = default_scene_config(p);
  std::vector<std::string> files;
  for (int i = 0; i < n; ++i) {
    PointCloud pts = simulate_sample_points(rays, scene, SimConfig{}, uint64_t(1000 + i));
    if (pts.size() == 0) pts = scan_points(simulate_sample(rays, scene, SimConfig{}, uint64_t(1000 + i)), p);
    if (every > 1) {
      const RingOrder order = rings_from_order(pts);
      PointCloud kept;
      for (size_t k = 0; k < pts.size(); ++k)
        if (order.ring[k] % every == 0) kept.points.push_back(pts.points[k]);
      pts = std::move(kept);
    }
    files.push_back((dir / (std::to_string(every) + "_" + std::to_string(i) + ".bin")).string());
    write_scan(files.back(), pts);
  }
  return files;
}

std::string out_of(const fs::path& dir, size_t i) { return (dir / ("out" + std::to_string(i) + ".ply")).string(); }

// Seconds a frame: the network alone on the frames' inputs (after one warm-up call).
double network_only(Upsampler& up, const std::vector<std::string>& files, int batch) {
  std::vector<Image> inputs;
  for (const auto& f : files) inputs.push_back(up.network_input(up.read_input(f)));
  up.predict({inputs[0]}, 1);
  const double t0 = now_s();
  up.predict(inputs, batch);
  return (now_s() - t0) / double(files.size());
}

// Seconds a frame in all and in each stage, one frame (batch) after another.
struct SerialTimes {
  double all = 0, read = 0, network = 0, finish = 0, write = 0;
};

SerialTimes one_after_another(Upsampler& up, const std::vector<std::string>& files, const fs::path& dir, int batch) {
  const size_t n = files.size();
  SerialTimes s;
  const double t0 = now_s();
  for (size_t first = 0; first < n; first += size_t(batch)) {
    double t = now_s();
    std::vector<RangeImage> b;
    std::vector<Image> in;
    for (size_t i = first; i < std::min(n, first + size_t(batch)); ++i) {
      b.push_back(up.read_input(files[i]));
      in.push_back(up.network_input(b.back()));
    }
    s.read += now_s() - t, t = now_s();
    const std::vector<Prediction> preds = up.predict(in, batch);
    s.network += now_s() - t, t = now_s();
    std::vector<UpsampleResult> rs;
    for (size_t k = 0; k < b.size(); ++k) rs.push_back(up.finish(b[k], preds[k]));
    s.finish += now_s() - t, t = now_s();
    for (size_t k = 0; k < rs.size(); ++k) write_scan(out_of(dir, first + k), rs[k].cloud);
    s.write += now_s() - t;
  }
  s.all = now_s() - t0;
  for (double* v : {&s.all, &s.read, &s.network, &s.finish, &s.write}) *v /= double(n);
  return s;
}

StreamStats overlapped(Upsampler& up, const std::vector<std::string>& files, const fs::path& dir, int batch) {
  StreamOptions so;
  so.batch = batch;
  return upsample_stream(
      up, files.size(), [&](size_t i) { return up.read_input(files[i]); },
      [&](size_t i, const UpsampleResult& r) { write_scan(out_of(dir, i), r.cloud); },
      [](size_t i, const std::string& why) { std::fprintf(stderr, "frame %zu: %s\n", i, why.c_str()); }, {}, so);
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// The three ways on the same files, side by side; the network alone and
// overlapped in alternating rounds, each round's ratio on the same few
// seconds of a shared machine.
void measure(Upsampler& up, const std::vector<std::string>& files, const fs::path& dir, const Options& o) {
  std::string rows_from;
  up.read_input(files[0], &rows_from);
  std::printf("  rows: %s\n", rows_from.c_str());
  const double n = double(files.size());
  const SerialTimes t = one_after_another(up, files, dir, o.batch);
  std::vector<double> network, stream, ratio;
  StreamStats s;
  for (int r = 0; r < o.rounds; ++r) {
    network.push_back(network_only(up, files, o.batch));
    s = overlapped(up, files, dir, o.batch);
    stream.push_back(s.wall_s / n);
    ratio.push_back(network.back() / stream.back());
  }
  const double net = median(network), str = median(stream);
  std::string rounds;
  for (double q : ratio) rounds += (rounds.empty() ? "" : ", ") + std::to_string(int(std::lround(100 * q))) + "%";
  std::printf("  network only      %7.1f ms a frame  %6.2f frames/s  (median of %d rounds)\n", 1e3 * net, 1 / net,
              o.rounds);
  std::printf("  one after another %7.1f ms a frame  %6.2f frames/s  = %3.0f%% of the network's rate\n", 1e3 * t.all,
              1 / t.all, 100 * net / t.all);
  std::printf("    per frame: read+project %.1f ms, network %.1f ms, unproject %.1f ms, write %.1f ms\n", 1e3 * t.read,
              1e3 * t.network, 1e3 * t.finish, 1e3 * t.write);
  std::printf("  overlapped        %7.1f ms a frame  %6.2f frames/s  = %3.0f%% of the network's rate (rounds: %s)\n",
              1e3 * str, 1 / str, 100 * median(ratio), rounds.c_str());
  std::printf("    busy per frame (last round, sharing the cores): read+project %.1f ms, network %.1f ms, "
              "unproject+write %.1f ms\n",
              1e3 * s.read_s / n, 1e3 * s.network_s / n, 1e3 * s.write_s / n);
  std::printf("  a %.0f Hz sensor: %s (%.2f frames/s overlapped)\n", o.sensor_hz,
              1 / str >= o.sensor_hz ? "real time" : "NOT real time", 1 / str);
}

int run(const Options& o) {
  at::set_num_threads(o.threads);
  UpsamplerOptions uo;
  uo.checkpoint = o.checkpoint;
  uo.profile = o.profile;
  uo.precision = o.precision;
  Upsampler up(uo);
  const fs::path dir = fs::temp_directory_path() / ("tulip_bench_upsample_" + std::to_string(getpid()));
  fs::create_directories(dir);
  struct Cleanup {
    fs::path d;
    ~Cleanup() { fs::remove_all(d); }
  } cleanup{dir};
  const SensorProfile& p = up.high_profile();
  std::printf("upsample: %d simulated %s scans, model %s (%s), %d threads, batch %d\n", o.frames, p.name.c_str(),
              up.options().checkpoint.c_str(), precision_name(resolve_precision(o.precision)).c_str(), o.threads,
              o.batch);
  std::printf("%d-ring scans (a sensor with the model's input rows):\n", up.low_profile().rows);
  measure(up, write_scans(p, o.frames, up.factor(), dir), dir, o);
  std::printf("%d-ring scans (whole scans of %s, rows 0, %d, ... kept: the evaluation case):\n", p.full_rows,
              p.name.c_str(), up.factor());
  measure(up, write_scans(p, o.frames, 1, dir), dir, o);
  return 0;
}

BenchRegistrar reg(
    {"upsample", "Whole scans end to end (read, project, network, unproject, write): frames/s vs the network alone",
     [](CLI::App& app) -> std::function<int()> {
       auto o = std::make_shared<Options>();
       cli::add_checkpoint(app, o->checkpoint, "the model shipped for --profile");
       cli::add_profile(app, o->profile, "of the simulated scans")->capture_default_str();
       app.add_option("--frames", o->frames, "Simulated scans to upsample")->capture_default_str();
       app.add_option("--batch", o->batch, "Frames per network call")->capture_default_str();
       app.add_option("--rounds", o->rounds, "Alternating rounds of the network alone and overlapped")
           ->capture_default_str();
       app.add_option("--threads", o->threads, "Intra-op threads")->capture_default_str();
       app.add_option("--sensor-hz", o->sensor_hz, "Frame rate to compare with")->capture_default_str();
       add_precision(app, o->precision);
       return [o] {
         Options v = *o;
         v.frames = std::max(1, v.frames);
         v.batch = std::max(1, v.batch);
         v.threads = std::max(1, v.threads);
         v.rounds = std::max(1, v.rounds);
         return run(v);
       };
     }});

}  // namespace bench_upsample
}  // namespace tulip::cli
