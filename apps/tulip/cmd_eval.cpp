// `tulip eval`: a validation split through TULIP and the classical
// baselines (infer/evaluate.h): per-frame JSONL, summary.json, the table.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>

#include "apps/tulip/command.h"
#include "apps/tulip/options.h"
#include "apps/tulip/scan_folder.h"
#include "eval/report.h"
#include "infer/evaluate.h"
#include "infer/shipped_models.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/progress.h"
#include "util/stop_signal.h"

namespace tulip {
namespace cmd_eval {  // named per file: the CLI is a unity build

namespace fs = std::filesystem;

struct Args {
  EvalOptions e;
  std::string protocol = "official", out;
  bool report = false, quiet = false;
  int report_frames = 3;
};

// No --checkpoint: tulip runs with the profile's shipped model when one
// ships, unless --method asks for baselines only.
void use_shipped_model(EvalOptions& e) {
  if (!e.model.checkpoint.empty()) return;
  const bool asked = std::find(e.methods.begin(), e.methods.end(), "tulip") != e.methods.end();
  if (!e.methods.empty() && !asked) return;
  e.model.checkpoint = asked ? require_shipped_model(e.model.profile, "--checkpoint") : find_shipped_model(e.model.profile);
  if (!e.model.checkpoint.empty())
    std::printf("model: %s (shipped for profile %s)\n", e.model.checkpoint.c_str(), e.model.profile.c_str());
  else
    std::printf("no model ships for profile %s: baselines only (give --checkpoint for tulip)\n", e.model.profile.c_str());
}

// summary.json goes last, and an earlier one first: a folder holding one
// holds the rest of the same run (a run killed while writing leaves none).
void write_results(const Args& a, const EvalResult& r) {
  const fs::path dir = a.out, summary = dir / "summary.json";
  std::error_code ec;
  fs::remove(summary, ec);
  if (ec) throw file_error(summary.string(), "cannot replace it: " + ec.message());
  write_atomic((dir / "frames.jsonl").string(), frames_jsonl(r));
  if (a.report) std::printf("wrote the report %s\n", write_report(a.out, report_input(r)).c_str());
  write_atomic(summary.string(), summary_json(r, a.e).dump(1) + "\n");
  std::printf("wrote %s and %s\n", (dir / "frames.jsonl").string().c_str(), summary.string().c_str());
}

int run(Args& a) {
  a.e.protocol = protocol_from_name(a.protocol);
  if (a.report && a.out.empty()) throw UsageError("--report needs --out DIR");
  if (a.report_frames < 0) throw UsageError("--report-frames must be >= 0");
  use_shipped_model(a.e);
  if (a.e.model.checkpoint.empty() && (a.e.model.mc_passes > 0 || !a.e.model.config.empty()))
    throw UsageError("--mc and --config need --checkpoint");
  a.e.keep_samples = a.report ? a.report_frames : 0;
  if (!a.out.empty()) cli::create_output_folder(a.out);  // before the work, which may be long
  Progress line;
  install_stop_handlers();
  const EvalResult r = evaluate_split(a.e, [&](size_t done, size_t total) {
    if (!a.quiet) line.update(strprintf("eval: %zu/%zu frames", done, total));
  });
  line.finish();
  std::printf("%s", comparison_table(r).c_str());
  if (!a.out.empty()) write_results(a, r);
  if (!r.stopped()) return 0;
  std::fprintf(stderr, "stopped: the results cover the first %zu of %zu frames\n", r.frame_names.size(), r.frames_asked);
  return 130;
}

cli::Registrar reg(
    {"eval", "Evaluate TULIP and the classical baselines on a validation split (paper-style table, JSON)",
     [](CLI::App& app) -> std::function<int()> {
       auto a = std::make_shared<Args>();
       auto& e = a->e;
       cli::add_model_options(app, e.model);
       app.get_option("--checkpoint")
           ->description("Model checkpoint or a shipped model's name (default: the model shipped for --profile; with "
                         "none, and with --method naming only baselines, no model runs)");
       app.add_option("--data", e.data, "Dataset root (ROOT/val/*.npy, or a CARLA tree)")->required();
       app.add_option("--low-data", e.low_data, "Separate low-res root (default: rows 0, f, 2f, ... of --data)");
       cli::add_profile(app, e.model.profile)
           ->capture_default_str();
       app.add_option("--method", e.methods,
                      "tulip | lidarsr | iln (the checkpoint's kind) | bilinear | nearest | bicubic, repeatable "
                      "(default: the model when one is given or ships, and the three interpolations, which "
                      "interpolate between the kept rows)")
           ->take_all();
       app.add_option("--protocol", a->protocol,
                      "official: the paper's (every pixel a point, zeros at the origin, MAE over all pixels); "
                      "valid: returned points only, MAE over pixels with a true return")
           ->capture_default_str();
       app.add_option("--factor", e.factor, "Vertical factor without a checkpoint (with one: the model's)")
           ->capture_default_str();
       app.add_option("--frames", e.frames, "Only the first N validation frames (0 = all)")->capture_default_str();
       app.add_option("--batch", e.batch, "Frames per network call")->capture_default_str();
       cli::add_output(app, a->out,
                      "Write frames.jsonl, the report and, once they are complete, summary.json here");
       app.add_flag("--report", a->report, "Write an HTML report with images and .ply clouds of a few frames");
       app.add_option("--report-frames", a->report_frames, "Frames shown in the report")->capture_default_str();
       cli::add_quiet(app, a->quiet);
       return [a] { return run(*a); };
     }});

}  // namespace cmd_eval
}  // namespace tulip
