#include "eval/summary.h"

#include <cmath>
#include <limits>

#include "util/error.h"

namespace tulip {

namespace {

std::vector<MetricSummary> summarize_scores(const std::vector<const Scores*>& scores) {
  std::vector<MetricSummary> out;
  for (const auto& [name, v] : score_values(Scores())) out.push_back({name, Stat{}});
  for (size_t k = 0; k < out.size(); ++k) {
    double sum = 0, sq = 0;
    size_t n = 0;
    for (const Scores* s : scores) {
      const double v = score_values(*s)[k].second;
      if (!std::isfinite(v)) continue;
      sum += v;
      ++n;
    }
    const double mean = n ? sum / double(n) : std::numeric_limits<double>::quiet_NaN();
    for (const Scores* s : scores) {
      const double v = score_values(*s)[k].second;
      if (std::isfinite(v)) sq += (v - mean) * (v - mean);
    }
    out[k].stat = {mean, n ? std::sqrt(sq / double(n)) : mean, n};
  }
  return out;
}

nlohmann::json value(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }

nlohmann::json scores_json(const Scores& s) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& [name, v] : score_values(s)) j[name] = value(v);
  return j;
}

nlohmann::json stats_json(const std::vector<MetricSummary>& list) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& m : list) j[m.name] = {{"mean", value(m.stat.mean)}, {"std", value(m.stat.std)}, {"n", m.stat.n}};
  return j;
}

}  // namespace

Summary summarize(const std::vector<FrameMetrics>& frames) {
  Summary s;
  s.frames = frames.size();
  std::vector<const Scores*> all;
  for (const auto& f : frames) all.push_back(&f.all);
  s.all = summarize_scores(all);
  for (size_t b = 0; b < range_bins().size(); ++b) {
    std::vector<const Scores*> in_bin;
    for (const auto& f : frames)
      if (b < f.bins.size()) in_bin.push_back(&f.bins[b]);
    s.bins.push_back(summarize_scores(in_bin));
  }
  return s;
}

const Stat& find_stat(const std::vector<MetricSummary>& list, const std::string& name) {
  for (const auto& m : list)
    if (m.name == name) return m.stat;
  throw UsageError("no metric named '" + name + "'");
}

nlohmann::json to_json(const FrameMetrics& m) {
  nlohmann::json bins = nlohmann::json::object();
  for (size_t b = 0; b < m.bins.size() && b < range_bins().size(); ++b) bins[range_bins()[b].name] = scores_json(m.bins[b]);
  return {{"all", scores_json(m.all)}, {"bins", bins}};
}

nlohmann::json to_json(const Summary& s) {
  nlohmann::json bins = nlohmann::json::object();
  for (size_t b = 0; b < s.bins.size(); ++b) bins[range_bins()[b].name] = stats_json(s.bins[b]);
  return {{"frames", s.frames}, {"all", stats_json(s.all)}, {"bins", bins}};
}

}  // namespace tulip
