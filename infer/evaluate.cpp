#include "infer/evaluate.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <sstream>

#include "data/dataset.h"
#include "eval/baselines.h"
#include "lidar/scan_io.h"
#include "util/error.h"
#include "util/progress.h"
#include "util/stop_signal.h"

namespace tulip {
namespace {

const std::vector<std::string> kBaselines = {"bilinear", "nearest", "bicubic"};

// The high-res profile of the dataset's files (no checkpoint): sized by the first val file.
SensorProfile data_profile(const EvalOptions& opt) {
  DataConfig probe = data_config(opt.data, resolve_profile(opt.model.profile), 1);
  probe.low_root = opt.low_data;
  const std::vector<FileEntry> files = list_split(probe, Split::Val);
  const RangeImage first = read_range_image(files.front().high);
  try {
    SensorProfile p = resolve_profile(opt.model.profile, first.rows, first.cols);
    if (p.row_stride == 1) return p;
  } catch (const UsageError& e) {
    throw file_error(files.front().high, std::to_string(first.rows) + "x" + std::to_string(first.cols) +
                                             " does not fit profile '" + opt.model.profile + "': " + e.what());
  }
  throw file_error(files.front().high, std::to_string(first.rows) + "x" + std::to_string(first.cols) +
                                           " is not a full-resolution image of profile '" + opt.model.profile + "'");
}

struct PaperRow {
  const char* set;
  int rows, cols;
  const char* method;
  double mae, iou, cd;
};
// The paper's 4x results (docs/reference.md) (official protocol).
const PaperRow kPaper[] = {
    {"kitti", 64, 1024, "bilinear", 2.0892, 0.1063, 0.6000}, {"kitti", 64, 1024, "TULIP", 0.4185, 0.4174, 0.1207},
    {"kitti", 64, 1024, "TULIP-L", 0.3708, 0.4329, 0.0992},  {"carla", 128, 2048, "bilinear", 1.8128, 0.1382, 0.7262},
    {"carla", 128, 2048, "TULIP-L", 0.7539, 0.5301, 0.1001}, {"durlar", 128, 2048, "bilinear", 2.4384, 0.1266, 0.6346},
    {"durlar", 128, 2048, "TULIP", 1.5432, 0.3562, 0.06484},
    {"kitti", 64, 1024, "LiDAR-SR", 0.5674, 0.1005, 0.2165}, {"kitti", 64, 1024, "ILN", 1.0528, 0.3342, 0.2787},
    {"carla", 128, 2048, "LiDAR-SR", 0.8216, 0.2581, 0.2044}, {"carla", 128, 2048, "ILN", 0.8592, 0.5006, 0.1855},
    {"durlar", 128, 2048, "LiDAR-SR", 1.5312, 0.1370, 0.1128}, {"durlar", 128, 2048, "ILN", 1.5720, 0.3430, 0.0893},
};

std::string pm(const Stat& s, int prec) {
  return s.n == 0 ? "n/a" : strprintf("%.*f ± %.*f", prec, s.mean, prec, s.std);
}

}  // namespace

std::vector<std::string> eval_methods(const std::vector<std::string>& requested, const std::string& model) {
  std::vector<std::string> out;
  if (requested.empty()) {
    if (!model.empty()) out.push_back(model);
    out.insert(out.end(), kBaselines.begin(), kBaselines.end());
    return out;
  }
  for (const std::string& m : requested) {
    if (is_kind_name(m)) {
      if (model.empty()) throw UsageError("method " + m + " needs a model checkpoint");
      if (m != model) throw UsageError("method " + m + " needs a " + m + " checkpoint; the one given is " + model);
    } else {
      interp_from_name(m);  // UsageError naming the allowed values
    }
    if (std::find(out.begin(), out.end(), m) == out.end()) out.push_back(m);
  }
  return out;
}

namespace {

struct StopNow {};  // thrown by the model's before_call: ends the split

// The checkpoint's Upsampler, its profile, factor and MC settings in `r`.
// A stop once a batch is done ends the split at the next network call (MC
// passes take long), dropping the batch in hand.
std::unique_ptr<Upsampler> open_model(const EvalOptions& opt, EvalResult& r) {
  UpsamplerOptions mo = opt.model;
  mo.before_call = [outer = opt.model.before_call, &r] {
    if (outer) outer();
    if (stop_requested() && !r.frame_names.empty()) throw StopNow{};
  };
  auto up = std::make_unique<Upsampler>(mo);
  r.profile = up->high_profile();
  r.factor = up->factor();
  r.mc = mo.mc_passes > 0;
  r.threshold = up->threshold();
  return up;
}

// Every method's metrics of `frames` into `r` (the model's predictions in
// `model_pred`), and their images while fewer than `keep` are kept.
void score_frames(const std::vector<Frame>& frames, const std::vector<Prediction>& model_pred, const Upsampler* up,
                  int keep, EvalResult& r) {
  const int low_rows = r.profile.rows / r.factor;
  for (size_t k = 0; k < frames.size(); ++k) {
    const Frame& f = frames[k];
    const bool kept = r.samples.size() < size_t(std::max(0, keep));
    if (kept) r.samples.push_back({f.name, f.high, f.low, {}});
    for (size_t m = 0; m < r.methods.size(); ++m) {
      const bool is_model = up && r.methods[m] == up->model_name();
      const std::vector<float> pred =
          is_model ? model_pred[k].mean.data
                   : upsample_rows(f.low.data, low_rows, f.low.cols, r.factor, interp_from_name(r.methods[m]));
      r.frames[m].push_back(evaluate_frame(f.high.data.data(), pred.data(), r.profile, r.factor, r.protocol,
                                           is_model && r.mc));
      if (kept) r.samples.back().pred.push_back(pred);
    }
    r.frame_names.push_back(f.name);
  }
}

}  // namespace

EvalResult evaluate_split(const EvalOptions& opt, const std::function<void(size_t, size_t)>& progress) {
  if (opt.frames < 0) throw UsageError("the number of frames must be >= 0, got " + std::to_string(opt.frames));
  const bool wants_model = opt.methods.empty() || std::any_of(opt.methods.begin(), opt.methods.end(), is_kind_name);
  EvalResult r;
  r.protocol = opt.protocol;
  std::unique_ptr<Upsampler> up;
  if (!opt.model.checkpoint.empty() && wants_model) {
    up = open_model(opt, r);
  } else {
    r.profile = data_profile(opt);
    r.factor = opt.factor;
  }
  r.methods = eval_methods(opt.methods, up ? up->model_name() : "");
  DataConfig cfg = data_config(opt.data, r.profile, r.factor, up ? up->net()->log_transform() : true);
  cfg.low_root = opt.low_data;
  const Dataset val(cfg, Split::Val);  // checks the first file's shape against the profile
  const size_t n = opt.frames > 0 ? std::min(val.size(), size_t(opt.frames)) : val.size();
  r.frames_asked = n;
  r.frames.assign(r.methods.size(), {});
  const size_t batch = size_t(std::max(1, opt.batch));
  for (size_t first = 0; first < n; first += batch) {
    std::vector<Frame> frames;
    std::vector<Image> inputs;
    for (size_t i = first; i < std::min(n, first + batch); ++i) {
      frames.push_back(val.frame(i));
      inputs.push_back(frames.back().input);
    }
    std::vector<Prediction> model_pred;
    try {
      if (up) model_pred = up->predict(inputs, int(batch));
    } catch (const StopNow&) {
      break;
    }
    score_frames(frames, model_pred, up.get(), opt.keep_samples, r);
    if (progress) progress(r.frame_names.size(), n);
    if (stop_requested()) break;
  }
  for (const auto& per_frame : r.frames) r.summaries.push_back(summarize(per_frame));
  return r;
}

std::string frames_jsonl(const EvalResult& r) {
  std::string out;
  for (size_t i = 0; i < r.frame_names.size(); ++i) {
    nlohmann::json methods = nlohmann::json::object();
    for (size_t m = 0; m < r.methods.size(); ++m) methods[r.methods[m]] = to_json(r.frames[m][i]);
    out += nlohmann::json{{"frame", r.frame_names[i]}, {"index", i}, {"methods", methods}}.dump() + "\n";
  }
  return out;
}

nlohmann::json summary_json(const EvalResult& r, const EvalOptions& opt) {
  nlohmann::json methods = nlohmann::json::object();
  for (size_t m = 0; m < r.methods.size(); ++m) methods[r.methods[m]] = to_json(r.summaries[m]);
  nlohmann::json j = {{"data", opt.data},
                      {"profile", r.profile.name},
                      {"rows", r.profile.rows},
                      {"cols", r.profile.cols},
                      {"factor", r.factor},
                      {"protocol", protocol_name(r.protocol)},
                      {"frames", r.frame_names.size()},
                      {"stopped", r.stopped()},
                      {"method_order", r.methods},
                      {"methods", methods}};
  if (r.stopped()) j["frames_asked"] = r.frames_asked;
  if (!opt.model.checkpoint.empty()) {
    j["checkpoint"] = opt.model.checkpoint;
    j["mc_passes"] = opt.model.mc_passes;
    if (r.mc) {
      j["mc_batch"] = opt.model.mc_batch;
      j["mc_threshold"] = r.threshold;
    }
  }
  return j;
}

namespace {
// Position of method `m` in `r`; UsageError(error) when it is not there.
size_t method_index(const EvalResult& r, const std::string& m, const std::string& error) {
  auto it = std::find(r.methods.begin(), r.methods.end(), m);
  if (it == r.methods.end()) throw UsageError(error);
  return size_t(it - r.methods.begin());
}
}  // namespace

HeadToHead head_to_head(const EvalResult& r, const std::string& a, const std::string& b) {
  auto frames_of = [&](const std::string& m) -> const std::vector<FrameMetrics>& {
    return r.frames[method_index(r, m, "head_to_head: no method '" + m + "' in the evaluation")];
  };
  const auto &fa = frames_of(a), &fb = frames_of(b);
  HeadToHead h;
  h.frames = std::min(fa.size(), fb.size());
  double sum = 0, sum_sq = 0;
  for (size_t i = 0; i < h.frames; ++i) {
    h.mae += fa[i].all.mae_m < fb[i].all.mae_m;
    h.iou += fa[i].all.iou > fb[i].all.iou;
    h.chamfer += fa[i].all.chamfer_sq_m2 < fb[i].all.chamfer_sq_m2;
    const double d = fa[i].all.iou - fb[i].all.iou;
    sum += d;
    sum_sq += d * d;
  }
  if (h.frames > 0) h.iou_gain = sum / double(h.frames);
  if (h.frames > 1)
    h.iou_gain_sd = std::sqrt(std::max(0.0, (sum_sq - sum * h.iou_gain) / double(h.frames - 1)));
  return h;
}

namespace {

std::string table_heading(const EvalResult& r) {
  std::ostringstream os;
  os << r.profile.name << " " << r.profile.rows / r.factor << "x" << r.profile.cols << " -> " << r.profile.rows << "x"
     << r.profile.cols << ", " << r.frame_names.size() << " frames"
     << (r.stopped() ? " (stopped: of " + std::to_string(r.frames_asked) + ")" : std::string()) << ", protocol "
     << protocol_name(r.protocol) << (r.mc ? ", tulip with MC dropout" : "") << "\n";
  return os.str();
}

std::string metric_rows(const EvalResult& r) {
  std::string out = strprintf("%-10s %-20s %-20s %-20s %-20s %-20s\n", "method", "MAE (m)", "IoU", "CD (m^2)",
                              "CD (m)", "F1");
  for (size_t m = 0; m < r.methods.size(); ++m) {
    const auto& s = r.summaries[m].all;
    out += strprintf("%-10s %-20s %-20s %-20s %-20s %-20s\n", r.methods[m].c_str(),
                     pm(find_stat(s, "mae_m"), 4).c_str(), pm(find_stat(s, "iou"), 4).c_str(),
                     pm(find_stat(s, "chamfer_sq_m2"), 4).c_str(), pm(find_stat(s, "chamfer_m"), 4).c_str(),
                     pm(find_stat(s, "f1"), 4).c_str());
  }
  return out;
}

// The paper's rows for this dataset (4x, official protocol only).
std::string paper_rows(const EvalResult& r) {
  if (r.factor != 4 || r.protocol != Protocol::Official) return "";
  std::string out;
  for (const PaperRow& p : kPaper)
    if (r.profile.name == p.set && r.profile.rows == p.rows && r.profile.cols == p.cols)
      out += strprintf("%-10s %-20.4f %-20.4f %-20.5g   (paper, %s)\n", p.method, p.mae, p.iou, p.cd, p.set);
  // The printed bilinear rows are far below what the reference's own metric
  // code gives bilinear on real frames; say so next to them.
  if (!out.empty())
    out += "(paper) rows are the paper's numbers, not measured here; its bilinear rows do not reproduce:\n"
           "the reference's own metric code gives bilinear IoU ~0.28-0.32 on real KITTI frames.\n";
  return out;
}

std::string range_bin_rows(const EvalResult& r) {
  std::string out = "\nper range bin (IoU / CD m^2, by ground-truth range):\n" + strprintf("%-10s", "method");
  for (const auto& b : range_bins()) out += strprintf(" %-20s", b.name.c_str());
  out += "\n";
  for (size_t m = 0; m < r.methods.size(); ++m) {
    out += strprintf("%-10s", r.methods[m].c_str());
    for (size_t b = 0; b < range_bins().size(); ++b) {
      const auto& s = r.summaries[m].bins[b];
      const Stat &iou = find_stat(s, "iou"), &cd = find_stat(s, "chamfer_sq_m2");
      out += strprintf(" %-20s", iou.n ? strprintf("%.4f / %.4f", iou.mean, cd.mean).c_str() : "n/a");
    }
    out += "\n";
  }
  return out;
}

// The model's frame-by-frame wins against each baseline.
std::string head_to_head_rows(const EvalResult& r) {
  const auto model = std::find_if(r.methods.begin(), r.methods.end(), is_kind_name);
  if (model == r.methods.end()) return "";
  std::string out;
  for (const std::string& m : r.methods) {
    if (is_kind_name(m) || m == "untrained") continue;  // baselines only
    const HeadToHead h = head_to_head(r, *model, m);
    out += strprintf("%s frame by frame: %s better on MAE %zu/%zu, IoU %zu/%zu, CD %zu/%zu; IoU gain %+.4f ± %.4f\n",
                     m.c_str(), model->c_str(), h.mae, h.frames, h.iou, h.frames, h.chamfer, h.frames, h.iou_gain,
                     h.iou_gain_sd);
  }
  return out.empty() ? out : "\n" + out;
}

}  // namespace

std::string comparison_table(const EvalResult& r) {
  return table_heading(r) + metric_rows(r) + paper_rows(r) + range_bin_rows(r) + head_to_head_rows(r);
}

ReportInput report_input(const EvalResult& r) {
  ReportInput in;
  in.title = "TULIP evaluation: " + r.profile.name;
  in.profile = r.profile;
  in.factor = r.factor;
  in.protocol = r.protocol;
  in.mc = r.mc;
  for (size_t m = 0; m < r.methods.size(); ++m) in.methods.emplace_back(r.methods[m], r.frames[m]);
  for (const EvalSample& s : r.samples) {
    std::string id = s.name;  // carla names are "TownNN/file": keep the panels' files in DIR
    for (char& c : id)
      if (c == '/' || c == '\\') c = '_';
    for (size_t m = 0; m < r.methods.size(); ++m) in.frames.push_back({id, r.methods[m], s.gt.data, s.pred[m]});
  }
  return in;
}

void append_method(EvalResult& into, const EvalResult& from, const std::string& name, const std::string& as) {
  const size_t m = method_index(from, name, "no method '" + name + "' to append");
  if (from.frame_names != into.frame_names || from.samples.size() != into.samples.size())
    throw UsageError("append_method: the two evaluations ran on different frames");
  into.methods.push_back(as);
  into.frames.push_back(from.frames[m]);
  into.summaries.push_back(from.summaries[m]);
  for (size_t i = 0; i < into.samples.size(); ++i) into.samples[i].pred.push_back(from.samples[i].pred[m]);
}

}  // namespace tulip

