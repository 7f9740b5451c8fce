// `tulip bench infer`: the fast inference path (infer/fast_tulip.h) against
// the plain module-by-module path, in the same run: forward time (median,
// min, max after warm-up), achieved GFLOP/s and its ratio to a large sgemm
// measured in the same run, peak memory; the same for Monte-Carlo dropout
// (N passes in batches of --mc-batch). The fast path runs in fp32 and, when
// --precision resolves to bf16, in bf16 too. --large adds tulip_large at
// 32x2048 -> 128x2048 (forward and MC).
#include <malloc.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cstdio>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include <torch/torch.h>

#include "apps/tulip/bench.h"
#include "apps/tulip/options.h"
#include "infer/fast_iln.h"
#include "infer/fast_lidarsr.h"
#include "infer/fast_tulip.h"
#include "infer/kernels/gemm.h"
#include "infer/mc_dropout.h"
#include "model/checkpoint.h"
#include "model/config.h"
#include "model/networks.h"
#include "model/tulip.h"

namespace tulip {
namespace bench_infer {  // named per file: the CLI is a unity build

struct Options {
  std::string model = "tulip";  // lidarsr, iln: their fast paths and the plain network
  std::string preset = "tulip_base";
  std::vector<int64_t> low{16, 1024}, high{64, 1024};
  int batch = 1, threads = 2, mc = 50, mc_batch = 8, repeat = 10, warmup = 2;
  bool json = false, large = false, no_plain = false, stages = false;  // per-phase times of the fast path
  std::string checkpoint;
  Precision precision = Precision::automatic;
};

// The paths a case times, in order: fast fp32, fast bf16 (when asked), plain.
struct Path {
  std::string name;
  Precision precision;
  bool plain;
};

std::vector<Path> paths_of(const Options& o) {
  std::vector<Path> p{{"fp32", Precision::fp32, false}};
  if (resolve_precision(o.precision) == Precision::bf16) p.push_back({"bf16", Precision::bf16, false});
  if (!o.no_plain) p.push_back({"plain", Precision::fp32, true});
  return p;
}

// "bf16 is 1.8x fp32", "fp32 is 3.9x plain": ratios of the paths' times.
nlohmann::json ratios(const nlohmann::json& r, const char* key) {
  nlohmann::json out;
  auto t = [&](const char* k) { return r[k][key].get<double>(); };
  if (r.contains("bf16")) out["bf16_over_fp32"] = t("fp32") / t("bf16");
  if (r.contains("plain")) out["fp32_over_plain"] = t("plain") / t("fp32");
  if (r.contains("plain") && r.contains("bf16")) out["bf16_over_plain"] = t("plain") / t("bf16");
  return out;
}

void print_ratios(const nlohmann::json& r) {
  if (!r.contains("speedup")) return;
  for (auto& [k, v] : r["speedup"].items()) std::printf("  %s: %.2fx\n", k.c_str(), v.get<double>());
}

double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// kB from a "Key:   123 kB" line of /proc/self/status.
long status_kb(const char* key) {
  std::ifstream in("/proc/self/status");
  std::string line;
  const std::string k = std::string(key) + ":";
  while (std::getline(in, line))
    if (line.compare(0, k.size(), k) == 0) return std::stol(line.substr(k.size()));
  return -1;
}

// Peak-memory window: returns freed heap to the OS, resets VmHWM to the
// current RSS (Linux clear_refs 5), remembers the baseline.
struct PeakMemory {
  long base_kb = 0;
  bool reset = false;
  void start() {
    malloc_trim(0);
    std::ofstream f("/proc/self/clear_refs");
    f << "5";
    f.flush();
    reset = static_cast<bool>(f);
    base_kb = status_kb("VmRSS");
  }
  nlohmann::json stop() const {
    const long hwm = status_kb("VmHWM");
    return {{"peak_rss_mb", double(hwm) / 1024.0},
            {"peak_above_start_mb", double(hwm - base_kb) / 1024.0},
            {"hwm_was_reset", reset}};
  }
};

struct Stats {
  double median = 0, min = 0, max = 0;
};

template <class F>
Stats time_it(int warmup, int repeat, F&& f) {
  for (int i = 0; i < warmup; ++i) f();
  std::vector<double> t;
  for (int i = 0; i < repeat; ++i) {
    const double t0 = now_s();
    f();
    t.push_back(now_s() - t0);
  }
  std::sort(t.begin(), t.end());
  return {t[t.size() / 2], t.front(), t.back()};
}

double sgemm_gflops() {
  const int64_t n = 2048;
  auto a = torch::rand({n, n}), b = torch::rand({n, n});
  auto c = torch::empty({n, n});
  Stats s = time_it(1, 5, [&] { torch::mm_out(c, a, b); });
  return 2.0 * double(n) * double(n) * double(n) / s.median / 1e9;
}

TulipNet make_net(const Options& o, const std::string& preset_name, Size2 low, Size2 high) {
  if (!o.checkpoint.empty()) return load_tulip(o.checkpoint, "", torch::kCPU);
  TulipNet net = make_tulip(preset(preset_name, low, high), 0);
  net->eval();
  return net;
}

nlohmann::json forward_case(FastTulip& fast, const Options& o, int64_t batch, double peak) {
  const ModelConfig& c = fast.config();
  torch::manual_seed(1);
  auto x = torch::rand({batch, c.in_chans, c.img_size[0], c.img_size[1]});
  const double gflop = fast.flops_per_sample() * double(batch) / 1e9;
  nlohmann::json out = {{"gflop", gflop}};
  for (const Path& path : paths_of(o)) {
    fast.set_precision(path.precision);
    PeakMemory mem;
    mem.start();
    Stats s = time_it(o.warmup, o.repeat, [&] {
      torch::Tensor y = path.plain ? fast.forward_plain(x) : fast.forward(x);
      (void)y;
    });
    nlohmann::json r = {{"median_s", s.median}, {"min_s", s.min}, {"max_s", s.max},
                        {"gflops", gflop / s.median}, {"of_sgemm", gflop / s.median / peak}};
    r.update(mem.stop());
    out[path.name] = r;
    if (o.stages && !path.plain) {
      // Where the fast path's time goes: seconds per call of each phase.
      fast.set_profiling(true);
      for (int i = 0; i < o.repeat; ++i) (void)fast.forward(x);
      for (auto& [name, t] : fast.profile()) out[path.name]["phases_s"].push_back({{"phase", name}, {"s", t / o.repeat}});
      fast.set_profiling(false);
    }
  }
  out["speedup"] = ratios(out, "median_s");
  return out;
}

// N MC passes of one frame in batches, folded into running sums (memory
// bounded by the batch, not N); returns seconds.
double mc_run(FastTulip& fast, const torch::Tensor& x1, int n, int mc_batch, bool plain) {
  fast.set_mc(true);
  const double t0 = now_s();
  torch::Tensor sum, sq;
  for (int done = 0; done < n; done += mc_batch) {
    const int64_t k = std::min(mc_batch, n - done);
    auto y = (plain ? fast.forward_plain(x1.expand({k, -1, -1, -1}).contiguous())
                    : fast.forward(x1.expand({k, -1, -1, -1}).contiguous()))
                 .to(torch::kDouble);
    auto s = y.sum(0), q = y.pow(2).sum(0);
    sum = sum.defined() ? sum + s : s;
    sq = sq.defined() ? sq + q : q;
  }
  const double t = now_s() - t0;
  fast.set_mc(false);
  return t;
}

nlohmann::json mc_case(FastTulip& fast, const Options& o, double peak) {
  const ModelConfig& c = fast.config();
  torch::manual_seed(2);
  auto x1 = torch::rand({1, c.in_chans, c.img_size[0], c.img_size[1]});
  const double gflop = fast.flops_per_sample() * double(o.mc) / 1e9;
  nlohmann::json out = {{"passes", o.mc}, {"mc_batch", o.mc_batch}, {"gflop", gflop}};
  for (const Path& path : paths_of(o)) {
    fast.set_precision(path.precision);
    if (!path.plain) mc_run(fast, x1, std::min(o.mc, o.mc_batch), o.mc_batch, false);  // warm-up
    PeakMemory mem;
    mem.start();
    const double t = mc_run(fast, x1, o.mc, o.mc_batch, path.plain);
    nlohmann::json r = {{"total_s", t}, {"per_pass_s", t / o.mc}, {"gflops", gflop / t}, {"of_sgemm", gflop / t / peak}};
    r.update(mem.stop());
    out[path.name] = r;
  }
  out["speedup"] = ratios(out, "total_s");
  return out;
}

void print_forward(const std::string& name, const nlohmann::json& r) {
  std::printf("%s: %.2f GFLOP per call\n", name.c_str(), r["gflop"].get<double>());
  for (const char* k : {"fp32", "bf16", "plain"}) {
    if (!r.contains(k)) continue;
    const auto& p = r[k];
    std::printf("  %-5s median %.4f s (min %.4f, max %.4f)  %.1f GFLOP/s = %.0f%% of sgemm  peak RSS %.0f MB (+%.0f MB)\n",
                k, p["median_s"].get<double>(), p["min_s"].get<double>(), p["max_s"].get<double>(),
                p["gflops"].get<double>(), 100 * p["of_sgemm"].get<double>(), p["peak_rss_mb"].get<double>(),
                p["peak_above_start_mb"].get<double>());
    if (p.contains("phases_s"))
      for (auto& ph : p["phases_s"])
        std::printf("    %-16s %.4f s\n", ph["phase"].get<std::string>().c_str(), ph["s"].get<double>());
  }
  print_ratios(r);
}

void print_mc(const std::string& name, const nlohmann::json& r) {
  std::printf("%s: MC dropout, %d passes in batches of %d\n", name.c_str(), r["passes"].get<int>(),
              r["mc_batch"].get<int>());
  for (const char* k : {"fp32", "bf16", "plain"}) {
    if (!r.contains(k)) continue;
    const auto& p = r[k];
    std::printf("  %-5s total %.3f s (%.4f s a pass)  %.1f GFLOP/s = %.0f%% of sgemm  peak RSS %.0f MB (+%.0f MB)\n", k,
                p["total_s"].get<double>(), p["per_pass_s"].get<double>(), p["gflops"].get<double>(),
                100 * p["of_sgemm"].get<double>(), p["peak_rss_mb"].get<double>(), p["peak_above_start_mb"].get<double>());
  }
  print_ratios(r);
}

// A baseline's forward timed, with the peak memory it took.
nlohmann::json timed_forward(const Options& o, const std::function<void()>& f) {
  PeakMemory mem;
  mem.start();
  const Stats s = time_it(o.warmup, o.repeat, f);
  nlohmann::json r = {{"batch", o.batch}, {"median_s", s.median}, {"min_s", s.min}, {"max_s", s.max}};
  r.update(mem.stop());
  return r;
}

// --mc passes of a baseline timed, with the peak memory they took.
nlohmann::json timed_mc(const Options& o, const std::function<McResult()>& f) {
  PeakMemory mem;
  mem.start();
  const double t0 = now_s();
  (void)f();
  const double t = now_s() - t0;
  nlohmann::json r = {{"passes", o.mc}, {"mc_batch", o.mc_batch}, {"total_s", t}, {"per_pass_s", t / o.mc}};
  r.update(mem.stop());
  return r;
}

// LiDAR-SR or ILN (random weights of the authors' architecture, or a
// checkpoint's): the forward through the model's fast path (fp32, and bf16
// when --precision resolves to it) and the plain network; MC dropout through
// LiDAR-SR's fast path and the plain network (ILN's fast path has no MC).
nlohmann::json baseline_case(const Options& o, ModelKind kind) {
  Network net = o.checkpoint.empty() ? make_network(default_spec(kind, {o.low[0], o.low[1]}, {o.high[0], o.high[1]}), 0)
                                     : load_network(o.checkpoint, "", torch::kCPU);
  net->eval();
  const Size2 low = net->input_size();
  torch::manual_seed(1);
  const auto x = torch::rand({o.batch, 1, low[0], low[1]}), x1 = x.narrow(0, 0, 1);
  nlohmann::json out = {{"case", kind_name(kind) + " " + size_text(low) + "->" + size_text(net->output_size())},
                        {"parameters", net->parameter_count()}, {"batch", o.batch}};
  std::unique_ptr<FastIln> iln;
  std::unique_ptr<FastLidarSr> lidarsr;
  if (auto n = std::dynamic_pointer_cast<IlnNetImpl>(net.ptr())) iln = std::make_unique<FastIln>(IlnNet(n));
  if (auto n = std::dynamic_pointer_cast<LidarSrNetImpl>(net.ptr())) lidarsr = std::make_unique<FastLidarSr>(LidarSrNet(n));
  for (const Path& p : paths_of(o)) {
    if (p.plain) continue;
    if (iln) {
      iln->set_precision(p.precision);
      out["fast_" + p.name] = timed_forward(o, [&] { (void)iln->forward(x); });
    }
    if (!lidarsr) continue;
    lidarsr->set_precision(p.precision);
    out["fast_" + p.name] = timed_forward(o, [&] { (void)lidarsr->forward(x); });
    if (o.mc > 0) out["mc_fast_" + p.name] = timed_mc(o, [&] { return mc_dropout(*lidarsr, x1, o.mc, o.mc_batch); });
  }
  if (o.no_plain) return out;
  out["forward"] = timed_forward(o, [&] { (void)net->forward(x); });
  if (o.mc > 0) out["mc"] = timed_mc(o, [&] { return mc_dropout(net, x1, o.mc, o.mc_batch); });
  return out;
}

void print_baseline(const nlohmann::json& r) {
  std::printf("%s (%lld parameters), batch %d:\n", r["case"].get<std::string>().c_str(),
              (long long)r["parameters"].get<int64_t>(), r["batch"].get<int>());
  for (const char* k : {"fast_fp32", "fast_bf16", "forward"}) {
    if (!r.contains(k)) continue;
    const auto& f = r[k];
    std::printf("  %-14s median %.4f s (min %.4f, max %.4f)  peak RSS %.0f MB\n",
                std::string(k) == "forward" ? "plain LibTorch" : k, f["median_s"].get<double>(),
                f["min_s"].get<double>(), f["max_s"].get<double>(), f["peak_rss_mb"].get<double>());
  }
  if (r.contains("forward"))
    for (const char* k : {"fast_fp32", "fast_bf16"})
      if (r.contains(k))
        std::printf("  %s is %.2fx plain\n", k, r["forward"]["median_s"].get<double>() / r[k]["median_s"].get<double>());
  for (const char* k : {"mc_fast_fp32", "mc_fast_bf16", "mc"}) {
    if (!r.contains(k)) continue;
    const auto& m = r[k];
    std::printf("  MC dropout (%s), %d passes in batches of %d: total %.3f s (%.4f s a pass)  peak RSS %.0f MB\n",
                std::string(k) == "mc" ? "plain" : k + 3, m["passes"].get<int>(), m["mc_batch"].get<int>(),
                m["total_s"].get<double>(), m["per_pass_s"].get<double>(), m["peak_rss_mb"].get<double>());
  }
}

int run(const Options& o) {
  at::set_num_threads(o.threads);
  torch::NoGradGuard no_grad;
  nlohmann::json all;
  const double peak = sgemm_gflops();
  all["threads"] = o.threads;
  all["sgemm_2048_gflops"] = peak;
  all["cpu_isa"] = kernels::cpu_isa();
  // Busy-waiting OpenMP threads collapse on a shared, loaded machine:
  // OMP_WAIT_POLICY=passive is the setting for that case.
  const char* policy = std::getenv("OMP_WAIT_POLICY");
  all["omp_wait_policy"] = policy ? policy : "";
  if (!o.json)
    std::printf("infer: %d threads (OMP_WAIT_POLICY=%s); sgemm 2048^3: %.1f GFLOP/s; oneDNN ISA %s\n", o.threads,
                policy ? policy : "unset", peak, kernels::cpu_isa().c_str());

  if (const ModelKind kind = parse_kind(o.model); kind != ModelKind::tulip) {
    all["cases"].push_back(baseline_case(o, kind));
    if (o.json) std::printf("%s\n", all.dump(2).c_str());
    else print_baseline(all["cases"][0]);
    return 0;
  }
  struct Case {
    std::string preset;
    Size2 low, high;
  };
  std::vector<Case> cases{{o.preset, {o.low[0], o.low[1]}, {o.high[0], o.high[1]}}};
  if (o.large) cases.push_back({"tulip_large", {32, 2048}, {128, 2048}});
  for (const Case& cs : cases) {
    const std::string name = cs.preset + " " + std::to_string(cs.low[0]) + "x" + std::to_string(cs.low[1]) + "->" +
                             std::to_string(cs.high[0]) + "x" + std::to_string(cs.high[1]);
    FastTulip fast(make_net(o, cs.preset, cs.low, cs.high));
    nlohmann::json entry = {{"case", name}, {"accelerated", fast.accelerated()}};
    entry["forward"] = forward_case(fast, o, o.batch, peak);
    entry["forward"]["batch"] = o.batch;
    if (!o.json) print_forward(name + ", batch " + std::to_string(o.batch), entry["forward"]);
    if (o.mc > 0) {
      entry["mc"] = mc_case(fast, o, peak);
      if (!o.json) print_mc(name, entry["mc"]);
    }
    all["cases"].push_back(entry);
  }
  if (o.json) std::printf("%s\n", all.dump(2).c_str());
  return 0;
}

cli::BenchRegistrar reg(
    {"infer", "Fast vs plain network inference: forward and MC dropout time, GFLOP/s, peak memory",
     [](CLI::App& app) -> std::function<int()> {
       auto o = std::make_shared<Options>();
       app.add_option("--model", o->model, "tulip | lidarsr | iln (the baselines: their fast paths beside the plain LibTorch network)")
           ->capture_default_str();
       cli::add_shape(app, o->preset, o->low, o->high, "Preset of the first case", "Low-res input H W (default 16 1024)",
                 "High-res output H W (default 64 1024)")
           ->capture_default_str();
       app.add_option("--batch", o->batch, "Forward batch size")->capture_default_str();
       app.add_option("--threads", o->threads, "Intra-op threads")->capture_default_str();
       app.add_option("--mc", o->mc, "MC dropout passes (0: no MC case)")->capture_default_str();
       app.add_option("--mc-batch", o->mc_batch, "MC passes per network call")->capture_default_str();
       app.add_option("--repeat", o->repeat, "Timed forward runs (after --warmup)")->capture_default_str();
       app.add_option("--warmup", o->warmup, "Untimed forward runs first")->capture_default_str();
       cli::add_checkpoint(app, o->checkpoint, "random weights of the preset");
       app.add_flag("--large", o->large, "Add tulip_large 32x2048->128x2048 (forward and MC)");
       app.add_flag("--no-plain", o->no_plain, "Skip the plain path (fast path only)");
       cli::add_precision(app, o->precision)->description(
           "fp32: the fast path in fp32; bf16 (or auto on a CPU with native bf16): in fp32 and bf16");
       app.add_flag("--stages", o->stages, "Time each phase of the fast path (embed, stages, head)");
       app.add_flag("--json", o->json, "Print JSON");
       return [o] {
         Options v = *o;
         v.batch = std::max(1, v.batch);
         v.threads = std::max(1, v.threads);
         v.mc_batch = std::max(1, v.mc_batch);
         v.repeat = std::max(1, v.repeat);
         v.warmup = std::max(0, v.warmup);
         return run(v);
       };
     }});

}  // namespace bench_infer
}  // namespace tulip
