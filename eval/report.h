// HTML evaluation report: summary table, range-bin plot (paper Fig. 5) and
// per-frame panels, written into one directory (each file atomically).
#pragma once
#include <string>
#include <utility>
#include <vector>

#include "eval/metrics.h"
#include "lidar/profile.h"

namespace tulip {

// One panel: a frame upsampled by one method.
struct ReportFrame {
  std::string name;    // frame id, e.g. the file stem
  std::string method;  // e.g. "tulip", "bilinear"
  std::vector<float> gt_norm, pred_norm;  // normalized high-res images; pred as the method output it
};

struct ReportInput {
  std::string title = "TULIP evaluation";
  SensorProfile profile;  // high-res profile of the images
  int factor = 4;
  Protocol protocol = Protocol::Official;
  bool mc = false;
  // Method name -> its per-frame metrics, in table order.
  std::vector<std::pair<std::string, std::vector<FrameMetrics>>> methods;
  std::vector<ReportFrame> frames;
};

// Writes DIR/index.html plus, per panel, <id>_gt.png, <id>_pred.png,
// <id>_error.png (|pred - gt| in metres), <id>_topdown.png (returned points
// seen from above: truth cyan, prediction orange, both white) and
// <id>_gt.ply / <id>_pred.ply (returned points). The panels show the
// prediction as the metrics see it (prepare_prediction). Creates DIR;
// returns the HTML path. UsageError when a panel's images do not fit the profile.
std::string write_report(const std::string& dir, const ReportInput& in);

}  // namespace tulip
