// A whole validation split through TULIP and the classical baselines, every
// method scored by the same routine (eval's evaluate_frame) on the same
// frames: what `tulip eval` prints and writes.
#pragma once
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "data/transforms.h"
#include "eval/metrics.h"
#include "eval/report.h"
#include "eval/summary.h"
#include "infer/upsampler.h"
#include "lidar/profile.h"

namespace tulip {

struct EvalOptions {
  std::string data;                  // dataset root (reference layout or CARLA tree)
  std::string low_data;              // optional separate low-res root
  std::vector<std::string> methods;  // the model's kind (tulip, lidarsr, iln), bilinear, nearest, bicubic; empty: all that can run
  Protocol protocol = Protocol::Official;
  int frames = 0;                    // first N validation frames, 0 = all
  int factor = 4;                    // without a checkpoint (with one, the model's)
  int batch = 8;                     // frames per network call (without MC)
  int keep_samples = 0;              // keep images of the first K frames (reports)
  UpsamplerOptions model;            // the sensor (model.profile) and the model; model.checkpoint empty: baselines only
};

// Images of one kept frame, normalized.
struct EvalSample {
  std::string name;
  Image gt, low;
  std::vector<std::vector<float>> pred;  // per method, as it came out (before clipping and row restoring)
};

struct EvalResult {
  SensorProfile profile;  // high-res
  int factor = 4;
  Protocol protocol = Protocol::Official;
  bool mc = false;
  float threshold = 0.f;                         // λ used by tulip with MC
  std::vector<std::string> methods;
  std::vector<std::string> frame_names;
  std::vector<std::vector<FrameMetrics>> frames;  // [method][frame]
  std::vector<Summary> summaries;                 // [method]
  std::vector<EvalSample> samples;
  size_t frames_asked = 0;  // the frames the split (and --frames) gave
  // A stop was requested (util/stop_signal.h): the frames before it only.
  bool stopped() const { return frame_names.size() < frames_asked; }
};

// The method list `requested` resolves to; `model` is the checkpoint's kind
// (tulip, lidarsr, iln) or "" without one. UsageError for unknown names and
// for a model method the checkpoint is not.
std::vector<std::string> eval_methods(const std::vector<std::string>& requested, const std::string& model);

// Progress: frames done, frames in all. A stop request (util/stop_signal.h)
// ends the split once a batch is done: after the batch in hand, or at the
// model's next network call, dropping that batch; the result covers the
// frames before and says so (stopped).
EvalResult evaluate_split(const EvalOptions& opt, const std::function<void(size_t, size_t)>& progress = {});

// One JSON line per frame: {"frame", "index", "methods": {m: metrics}}.
std::string frames_jsonl(const EvalResult& r);
// {"profile", "rows", "cols", "factor", "protocol", "frames", "mc", "methods": {m: summary}, ...}.
nlohmann::json summary_json(const EvalResult& r, const EvalOptions& opt);
// The paper-style table (MAE, IoU, CD, F1 as mean ± std per method; the
// paper's own rows for its datasets at 4x), IoU / CD per range bin, and
// tulip's frame-by-frame wins against each baseline.
std::string comparison_table(const EvalResult& r);

// Frame by frame: on how many frames method `a` has the lower MAE, the
// higher IoU and the lower chamfer distance than method `b`. A mean can hide
// a few frames carrying it; this says how often a method wins. UsageError
// when either method is not in `r`.
struct HeadToHead {
  size_t frames = 0, mae = 0, iou = 0, chamfer = 0;  // frames where a is better
  double iou_gain = 0, iou_gain_sd = 0;              // a's IoU - b's per frame: mean, sample sd
};
HeadToHead head_to_head(const EvalResult& r, const std::string& a, const std::string& b);

// What eval's write_report needs: every method's frames and the kept samples.
ReportInput report_input(const EvalResult& r);

// Adds method `name` of `from` to `into` as `as` (same frames, same order),
// e.g. an untrained network next to the trained one. UsageError otherwise.
void append_method(EvalResult& into, const EvalResult& from, const std::string& name, const std::string& as);

}  // namespace tulip
