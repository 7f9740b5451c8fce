// `tulip bench upsample`: whole scans through `tulip upsample`'s folder path,
// end to end (read .bin, project, network, unproject, write .ply) in frames/s,
// beside the network alone on the same frames: one frame after another, and
// through the stream of `tulip upsample` (infer/upsample_stream.h). Then a capture the
// same way (decode, project, network, unproject, write): --capture, or a
// simulated HDL-64E one. Simulated KITTI scans written to a scratch folder,
// so it needs no data.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <torch/torch.h>

#include "apps/tulip/bench.h"
#include "apps/tulip/convert_capture.h"
#include "apps/tulip/options.h"
#include "infer/upsample_stream.h"
#include "infer/upsampler.h"
#include "lidar/formats/pcap.h"
#include "lidar/rings.h"
#include "lidar/scan_io.h"
#include "sim/dataset.h"
#include "sim/scene.h"
#include "sim/simulate.h"
#include "util/bytes.h"

namespace tulip::cli {
namespace bench_upsample {  // named per file: the CLI is a unity build

namespace fs = std::filesystem;

struct Options {
  std::string checkpoint, profile = "kitti", capture;
  CaptureConvertArgs capture_reader;
  int frames = 0, batch = 1, threads = 2, rounds = 3;  // frames 0: default_frames
  double sensor_hz = 10;
  Precision precision = Precision::automatic;
};

// Enough batches for the stream's steady state: with only a few, filling and
// draining the queues (the first read and the last write overlap nothing)
// would weigh as much as the overlap being measured.
int default_frames(int batch) { return std::max(20, 8 * batch); }

double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// Simulated scans of the profile as .bin files in `dir`: whole scans, or
// (every > 1) only every `every`-th ring, as a sensor with that many times
// fewer beams gives them. Rings come from the storage order, as the reader
// finds them; an Ouster-like profile's files hold every pixel row by row
// (staggered), so there a ring is a row of `cols` points.
std::vector<std::string> write_scans(const SensorProfile& p, int n, int every, const fs::path& dir) {
  const RayTable rays = make_ray_table(p);
  const SceneConfig scene = default_scene_config(p);
  std::vector<std::string> files;
  for (int i = 0; i < n; ++i) {
    PointCloud pts = simulate_sample_points(rays, scene, SimConfig{}, uint64_t(1000 + i));
    if (pts.size() == 0) pts = scan_points(simulate_sample(rays, scene, SimConfig{}, uint64_t(1000 + i)), p);
    if (every > 1) {
      const bool by_index = p.model == BeamModel::Ouster;
      const RingOrder order = by_index ? RingOrder{} : rings_from_order(pts);
      PointCloud kept;
      for (size_t k = 0; k < pts.size(); ++k)
        if ((by_index ? int(k / size_t(p.cols)) : order.ring[k]) % every == 0) kept.points.push_back(pts.points[k]);
      pts = std::move(kept);
    }
    files.push_back((dir / (std::to_string(every) + "_" + std::to_string(i) + ".bin")).string());
    write_scan(files.back(), pts);
  }
  return files;
}

// Frame i's output, written as `tulip upsample` writes a folder's or a
// capture's: into a StagedFolder, committed every quarter second or so.
void write_output(StagedFolder& out, size_t i, const UpsampleResult& r) {
  WriteOptions wo;
  wo.durability = Durability::Deferred;
  write_scan(out.file("out" + std::to_string(i) + ".ply"), r.cloud, wo);
  out.commit_if_due();
}

// A stream's stats, with the time of publishing its folder at the end
// (counted in stats.wall_s too).
struct Streamed {
  StreamStats stats;
  double publish_s = 0;
};

// run(out) with its files in a StagedFolder at `target`, as `tulip upsample`
// writes: a folder input's into the output folder it creates first, files
// revealed at each commit; a capture's into a new folder revealed whole.
Streamed staged_stream(const fs::path& target, StagedFolder::Reveal reveal,
                       const std::function<StreamStats(StagedFolder&)>& run) {
  if (reveal == StagedFolder::Reveal::AtEachCommit) fs::create_directories(target);
  StagedFolder out(target, reveal);
  Streamed s{run(out)};
  const double t = now_s();
  out.publish();
  s.publish_s = now_s() - t;
  s.stats.wall_s += s.publish_s;
  fs::remove_all(target);
  return s;
}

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
  fs::create_directories(dir / "serial");
  StagedFolder out(dir / "serial", StagedFolder::Reveal::AtEachCommit);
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
    for (size_t k = 0; k < rs.size(); ++k) write_output(out, first + k, rs[k]);
    s.write += now_s() - t;
  }
  const double t = now_s();
  out.publish();
  s.write += now_s() - t;
  s.all = now_s() - t0;
  fs::remove_all(dir / "serial");
  for (double* v : {&s.all, &s.read, &s.network, &s.finish, &s.write}) *v /= double(n);
  return s;
}

Streamed overlapped(Upsampler& up, const std::vector<std::string>& files, const fs::path& dir, int batch) {
  StreamOptions so;
  so.batch = batch;
  return staged_stream(dir / "folder", StagedFolder::Reveal::AtEachCommit, [&](StagedFolder& out) {
    return upsample_stream(
        up, files.size(), [&](size_t i) { return up.read_input(files[i]); },
        [&](size_t i, const UpsampleResult& r) { write_output(out, i, r); },
        [](size_t i, const std::string& why) { std::fprintf(stderr, "frame %zu: %s\n", i, why.c_str()); }, {}, so);
  });
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// The network alone and overlapped in alternating rounds, each round's
// ratio on the same few seconds of a shared machine.
struct Rounds {
  double network = 0, stream = 0, ratio = 0;  // seconds a frame, medians
  std::string ratios;                         // each round's, in %
  Streamed last;
};

Rounds alternate(int rounds, const std::function<double()>& network_s, const std::function<Streamed()>& stream) {
  std::vector<double> network, per_frame, ratio;
  Rounds r;
  for (int i = 0; i < rounds; ++i) {
    network.push_back(network_s());
    r.last = stream();
    per_frame.push_back(r.last.stats.wall_s / double(std::max<size_t>(1, r.last.stats.frames)));
    ratio.push_back(network.back() / per_frame.back());
    r.ratios += (r.ratios.empty() ? "" : ", ") + std::to_string(int(std::lround(100 * ratio.back()))) + "%";
  }
  r.network = median(network), r.stream = median(per_frame), r.ratio = median(ratio);
  return r;
}

void print_rounds(const Rounds& r, int rounds, const char* overlapped, double sensor_hz) {
  std::printf("  network only      %7.1f ms a frame  %6.2f frames/s  (median of %d rounds)\n", 1e3 * r.network,
              1 / r.network, rounds);
  std::printf("  %-17s %7.1f ms a frame  %6.2f frames/s  = %3.0f%% of the network's rate (rounds: %s)\n", overlapped,
              1e3 * r.stream, 1 / r.stream, 100 * r.ratio, r.ratios.c_str());
  const StreamStats& last = r.last.stats;
  const double n = double(std::max<size_t>(1, last.frames));
  std::printf("    busy per frame (last round, sharing the cores): read+project %.1f ms, network %.1f ms, "
              "unproject+write %.1f ms; publishing the folder at the end %.0f ms (in the time above)\n",
              1e3 * last.read_s / n, 1e3 * last.network_s / n, 1e3 * last.write_s / n, 1e3 * r.last.publish_s);
  std::printf("  a %.0f Hz sensor: %s (%.2f frames/s overlapped)\n", sensor_hz,
              1 / r.stream >= sensor_hz ? "real time" : "NOT real time", 1 / r.stream);
}

// The three ways on the same files, side by side.
void measure(Upsampler& up, const std::vector<std::string>& files, const fs::path& dir, const Options& o) {
  std::string rows_from;
  up.read_input(files[0], &rows_from);
  std::printf("  rows: %s\n", rows_from.c_str());
  const SerialTimes t = one_after_another(up, files, dir, o.batch);
  const Rounds r = alternate(
      o.rounds, [&] { return network_only(up, files, o.batch); }, [&] { return overlapped(up, files, dir, o.batch); });
  std::printf("  one after another %7.1f ms a frame  %6.2f frames/s  = %3.0f%% of the network's rate\n", 1e3 * t.all,
              1 / t.all, 100 * r.network / t.all);
  std::printf("    per frame: read+project %.1f ms, network %.1f ms, unproject %.1f ms, write %.1f ms\n", 1e3 * t.read,
              1e3 * t.network, 1e3 * t.finish, 1e3 * t.write);
  print_rounds(r, o.rounds, "overlapped", o.sensor_hz);
}

// ------------------------------------------------------------------ captures

// Firing `slot` (0-5) of an HDL-64E packet: the upper block (lasers 0-31)
// and the lower one (32-63) at one azimuth, from column `col` of img.
void put_firing(std::string& packet, int slot, const RangeImage& img, int col, uint32_t az_cdeg) {
  for (int half = 0; half < 2; ++half) {
    const size_t at = size_t(2 * slot + half) * 100;
    put_le(packet, at, half ? 0xddff : 0xeeff, 2);
    put_le(packet, at + 2, az_cdeg, 2);
    for (int ch = 0; ch < 32; ++ch) {
      const int row = 32 * half + ch;
      const size_t px = size_t(row) * size_t(img.cols) + size_t(col);
      const float r = row < img.rows ? img.range[px] : 0.f, refl = row < img.rows ? img.intensity[px] : 0.f;
      put_le(packet, at + 4 + 3 * size_t(ch), r > 0 && r < 130 ? uint32_t(r / 0.002f) : 0, 2);  // 2 mm units
      packet[at + 6 + 3 * size_t(ch)] = char(uint8_t(std::clamp(255 * refl, 0.f, 255.f)));
    }
  }
}

// An HDL-64E capture of simulated scans of profile p (64 rows): row r is
// laser r (the nominal table's lasers fall in elevation from 0 to 63, as
// rows do), 2048 firings a turn as the sensor fires at 10 Hz, six firings
// (upper + lower block pairs) a packet.
std::string write_hdl64_capture(const SensorProfile& p, int turns, const fs::path& dir) {
  const RayTable rays = make_ray_table(p);
  const SceneConfig scene = default_scene_config(p);
  constexpr int kFirings = 2048;
  std::string pcap = pcap_file_header();
  uint16_t id = 0;
  std::string packet(1206, '\0');
  uint64_t t_us = 0;
  for (int turn = 0, slot = 0; turn < turns; ++turn) {
    const RangeImage img = simulate_sample(rays, scene, SimConfig{}, uint64_t(2000 + turn));
    for (int f = 0; f < kFirings; ++f, t_us += 48) {
      put_firing(packet, slot, img, f * img.cols / kFirings, uint32_t(f * 36000 / kFirings));
      if (++slot == 6) {
        put_le(packet, 1200, uint32_t(t_us % 3600000000ull), 4);
        const std::string frame = ethernet_header() + ipv4_packet(udp_datagram(packet, 2368), id++);
        pcap += pcap_record(frame, (1700000000000000ull + t_us) * 1000);
        slot = 0;
      }
    }
  }
  const fs::path path = dir / "hdl64.pcap";
  std::ofstream out(path, std::ios::binary);
  if (!out.write(pcap.data(), std::streamsize(pcap.size()))) throw file_error(path.string(), "cannot write the capture");
  return path.string();
}

void measure_capture(Upsampler& up, const std::string& path, const CaptureOptions& opt, const fs::path& dir,
                     const Options& o) {
  // One read: the network's inputs of the frames, and the time of decoding
  // alone (clouds only, as the stream asks for them; the projection's time taken off).
  CaptureOptions clouds_only = opt;
  clouds_only.image = false;
  std::vector<Image> inputs;
  double projecting = 0;
  const double start = now_s();
  read_capture(path, clouds_only, [&](CaptureFrame& f) {
    const double t = now_s();
    inputs.push_back(up.network_input(up.low_image(f.cloud, path)));
    projecting += now_s() - t;
    return true;
  });
  const size_t frames = inputs.size();
  if (frames == 0) throw file_error(path, "has no complete frame");
  const double decode = (now_s() - start - projecting) / double(frames);
  StreamOptions so;
  so.batch = o.batch;
  auto network = [&] {
    up.predict({inputs[0]}, 1);
    const double t0 = now_s();
    up.predict(inputs, o.batch);
    return (now_s() - t0) / double(inputs.size());
  };
  auto stream = [&] {
    return staged_stream(dir / "capture", StagedFolder::Reveal::AtPublish, [&](StagedFolder& out) {
      return upsample_capture(
          up, path, opt,
          [&](size_t i, const UpsampleResult& r) { write_output(out, i, r); },
          [](size_t i, const std::string& why) { std::fprintf(stderr, "frame %zu: %s\n", i, why.c_str()); }, {}, so);
    });
  };
  std::printf("  %zu complete frame%s; decoding alone %.1f ms a frame (clouds, one thread)\n", frames,
              frames == 1 ? "" : "s", 1e3 * decode);
  print_rounds(alternate(o.rounds, network, stream), o.rounds, "tulip upsample", o.sensor_hz);
}

int run(const Options& o) {
  if (!o.capture.empty() && !o.capture_reader.given())
    throw UsageError("--capture " + o.capture + ": give --meta META.json (Ouster) or --sensor MODEL (Velodyne)");
  const CaptureOptions capture = o.capture.empty() ? CaptureOptions{} : capture_options(o.capture_reader, o.capture, 0);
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
  if (!o.capture.empty()) {
    std::printf("capture %s (decoded, projected, upsampled and written as `tulip upsample` does):\n", o.capture.c_str());
    measure_capture(up, o.capture, capture, dir, o);
  } else if (p.full_rows == 64 && p.model != BeamModel::Ouster) {  // an HDL-64E-like profile
    std::printf("a simulated HDL-64E capture (%d turns of simulated %s scans as packets, 2048 firings a turn; "
                "--capture for yours):\n", o.frames + 2, p.name.c_str());
    CaptureOptions opt;
    opt.sensor = "hdl64";
    measure_capture(up, write_hdl64_capture(p, o.frames + 2, dir), opt, dir, o);
  }
  return 0;
}

BenchRegistrar reg(
    {"upsample", "Scans and a capture end to end (read, project, network, unproject, write): frames/s vs the network alone",
     [](CLI::App& app) -> std::function<int()> {
       auto o = std::make_shared<Options>();
       cli::add_checkpoint(app, o->checkpoint, "the model shipped for --profile");
       cli::add_profile(app, o->profile, "of the simulated scans")->capture_default_str();
       app.add_option("--frames", o->frames, "Simulated scans to upsample (default: 20, or 8 batches when more)");
       app.add_option("--batch", o->batch, "Frames per network call")->capture_default_str();
       app.add_option("--rounds", o->rounds, "Alternating rounds of the network alone and overlapped")
           ->capture_default_str();
       app.add_option("--threads", o->threads, "Intra-op threads")->capture_default_str();
       app.add_option("--sensor-hz", o->sensor_hz, "Frame rate to compare with")->capture_default_str();
       add_precision(app, o->precision);
       app.add_option("--capture", o->capture, "A capture (.pcap) to measure too, with its reader's options below");
       add_capture_reader_options(app, o->capture_reader);
       return [o] {
         Options v = *o;
         v.batch = std::max(1, v.batch);
         v.frames = v.frames > 0 ? v.frames : default_frames(v.batch);
         v.threads = std::max(1, v.threads);
         v.rounds = std::max(1, v.rounds);
         return run(v);
       };
     }});

}  // namespace bench_upsample
}  // namespace tulip::cli
