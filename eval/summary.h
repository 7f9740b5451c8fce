// Dataset figures: mean ± std of the per-frame scores, and JSON forms.
#pragma once
#include <cstddef>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "eval/metrics.h"

namespace tulip {

struct Stat {
  double mean, std;  // population std (ddof 0) over the frames where the score is defined
  size_t n = 0;      // those frames; NaN mean/std when 0
};

struct MetricSummary {
  std::string name;  // as score_values()
  Stat stat;
};

struct Summary {
  size_t frames = 0;
  std::vector<MetricSummary> all;
  std::vector<std::vector<MetricSummary>> bins;  // parallel to range_bins()
};

Summary summarize(const std::vector<FrameMetrics>& frames);
// The stat of `name` in a list; UsageError when absent.
const Stat& find_stat(const std::vector<MetricSummary>& list, const std::string& name);

// {"all": {metric: value}, "bins": {"0-10m": {...}, ...}}; undefined (NaN) values -> null.
nlohmann::json to_json(const FrameMetrics& m);
// {"frames": n, "all": {metric: {"mean", "std", "n"}}, "bins": {...}}.
nlohmann::json to_json(const Summary& s);

}  // namespace tulip
