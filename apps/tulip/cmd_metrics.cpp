// `tulip metrics`: the metrics of docs/reference.md (Evaluation protocol) of one ground-truth / prediction pair.
#include <cstdio>
#include <iostream>

#include "apps/tulip/command.h"
#include "apps/tulip/shared_options.h"
#include "eval/frame_io.h"
#include "eval/metrics.h"
#include "eval/summary.h"
#include "util/atomic_file.h"
#include "util/error.h"

namespace tulip {
namespace cmd_metrics {  // named per file: the CLI is a unity build

struct Args {
  std::string gt, pred, profile, protocol = "official", json;
  int downsample = 4;
  int mc = 0;  // MC passes the prediction came from (0: one plain forward)
};

// The profile for an image of this size; a size the profile cannot take is a data error.
SensorProfile profile_for(const Args& a, const NormImage& gt) {
  resolve_profile(a.profile);  // an unknown name stays a usage error
  SensorProfile p;
  try {
    p = resolve_profile(a.profile, gt.rows, gt.cols);
  } catch (const UsageError& e) {
    throw file_error(a.gt, std::to_string(gt.rows) + " x " + std::to_string(gt.cols) + " does not fit profile '" +
                               a.profile + "': " + e.what());
  }
  if (p.row_stride != 1)
    throw file_error(a.gt, std::to_string(gt.rows) + " x " + std::to_string(gt.cols) + " is a low-res input size of profile '" +
                               a.profile + "'; metrics compare full-resolution images");
  if (p.rows != gt.rows || p.cols != gt.cols)
    throw file_error(a.gt, std::to_string(gt.rows) + " x " + std::to_string(gt.cols) + " does not fit profile '" +
                               a.profile + "' (" + std::to_string(p.rows) + " x " + std::to_string(p.cols) + ")");
  return p;
}

void print_table(const FrameMetrics& m) {
  std::printf("%-16s %12s", "metric", "all");
  for (const auto& b : range_bins()) std::printf(" %12s", b.name.c_str());
  std::printf("\n");
  const auto names = score_values(m.all);
  for (size_t k = 0; k < names.size(); ++k) {
    std::printf("%-16s %12.6g", names[k].first.c_str(), names[k].second);
    for (const Scores& b : m.bins) std::printf(" %12.6g", score_values(b)[k].second);
    std::printf("\n");
  }
}

int run(const Args& a) {
  const Protocol protocol = protocol_from_name(a.protocol);
  const NormImage gt = read_norm_image(a.gt), pred = read_norm_image(a.pred);
  if (gt.rows != pred.rows || gt.cols != pred.cols)
    throw file_error(a.pred, "shape " + std::to_string(pred.rows) + " x " + std::to_string(pred.cols) +
                                 " differs from the ground truth's " + std::to_string(gt.rows) + " x " +
                                 std::to_string(gt.cols) + " (" + a.gt + ")");
  const SensorProfile profile = profile_for(a, gt);
  if (a.downsample < 1 || gt.rows % a.downsample != 0)
    throw UsageError("--factor " + std::to_string(a.downsample) + " does not divide the " +
                     std::to_string(gt.rows) + " rows of " + a.gt);
  const FrameMetrics m = evaluate_frame(gt.data.data(), pred.data.data(), profile, a.downsample, protocol, a.mc > 0);
  std::printf("%s vs %s: profile %s %dx%d, factor %d, protocol %s%s\n", a.pred.c_str(), a.gt.c_str(),
              profile.name.c_str(), gt.rows, gt.cols, a.downsample, protocol_name(protocol), a.mc > 0 ? ", mc" : "");
  print_table(m);
  if (!a.json.empty()) {
    nlohmann::json j = {{"gt", a.gt},          {"pred", a.pred},         {"profile", profile.name},
                        {"rows", gt.rows},     {"cols", gt.cols},        {"downsample", a.downsample},
                        {"protocol", protocol_name(protocol)}, {"mc_passes", a.mc}, {"metrics", to_json(m)}};
    write_atomic(a.json, j.dump(1) + "\n");
  }
  return 0;
}

cli::Registrar reg({"metrics", "Upsampling metrics (MAE, chamfer, voxel IoU/F1, range bins) of one frame pair",
                    [](CLI::App& app) -> std::function<int()> {
                      auto a = std::make_shared<Args>();
                      app.add_option("--gt", a->gt, "Ground truth: normalized H x W range image (.npy)")->required();
                      app.add_option("--pred", a->pred, "Prediction: normalized H x W range image (.npy)")->required();
                      cli::add_profile(app, a->profile)
                          ->required();
                      app.add_option("--factor,--downsample", a->downsample,
                                     "Vertical factor: rows 0, f, 2f, ... are the measured input rows")
                          ->capture_default_str();
                      app.add_option("--protocol", a->protocol,
                                     "official: the paper's (every pixel a point, zeros at the origin, MAE over all "
                                     "pixels); valid: returned points only, MAE over pixels with a true return")
                          ->capture_default_str();
                      app.add_option("--mc", a->mc,
                                     "MC dropout passes the prediction came from, as in upsample and eval (0: one "
                                     "plain forward; > 0: kitti keeps [0, 1])")
                          ->check(CLI::NonNegativeNumber)
                          ->capture_default_str();
                      app.add_option("--json", a->json, "Also write the metrics here as JSON");
                      return [a] { return run(*a); };
                    }});

}  // namespace cmd_metrics
}  // namespace tulip
