#include "eval/report.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include "eval/report_assets.h"
#include "eval/summary.h"
#include "lidar/prediction.h"
#include "lidar/projection.h"
#include "lidar/scan_io.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/png.h"

namespace tulip {

namespace {

// Columns of the summary table: (metric, heading, decimals).
struct Column {
  const char* metric;
  const char* heading;
  int decimals;
};
const Column kColumns[] = {{"mae_m", "MAE (m) &darr;", 4},      {"chamfer_sq_m2", "CD (m&sup2;) &darr;", 4},
                           {"chamfer_m", "CD (m) &darr;", 4},    {"iou", "IoU &uarr;", 4},
                           {"precision", "Precision &uarr;", 4}, {"recall", "Recall &uarr;", 4},
                           {"f1", "F1 &uarr;", 4}};

std::string html_escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '<') o += "&lt;";
    else if (c == '>') o += "&gt;";
    else if (c == '&') o += "&amp;";
    else if (c == '"') o += "&quot;";
    else o += c;
  }
  return o;
}

// A file-name-safe id.
std::string slug(const std::string& s) {
  std::string o;
  for (char c : s) o += (std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '.') ? c : '_';
  return o;
}

std::string fmt(double v, int decimals) {
  if (!std::isfinite(v)) return "&ndash;";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

std::string summary_table(const std::vector<std::pair<std::string, Summary>>& sums, int bin) {
  std::ostringstream h;
  h << "<table><tr><th>method</th><th>frames</th>";
  for (const auto& c : kColumns) h << "<th>" << c.heading << "</th>";
  h << "</tr>\n";
  for (const auto& [method, s] : sums) {
    const auto& list = bin < 0 ? s.all : s.bins[size_t(bin)];
    h << "<tr><td>" << html_escape(method) << "</td><td>" << s.frames << "</td>";
    for (const auto& c : kColumns) {
      const Stat& st = find_stat(list, c.metric);
      h << "<td>" << fmt(st.mean, c.decimals) << " &plusmn; " << fmt(st.std, c.decimals) << "</td>";
    }
    h << "</tr>\n";
  }
  h << "</table>\n";
  return h.str();
}

// One line chart: metric mean per range bin (0-10 ... 30+), one line per method.
std::string bin_chart(const std::vector<std::pair<std::string, Summary>>& sums, const char* metric,
                      const char* title) {
  static const char* colours[] = {"#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"};
  const int nbins = 4, w = 420, h = 260, left = 60, right = 120, top = 30, bottom = 40;
  double hi = 0;
  for (const auto& [m, s] : sums)
    for (int b = 0; b < nbins; ++b) {
      const double v = find_stat(s.bins[size_t(b)], metric).mean;
      if (std::isfinite(v)) hi = std::max(hi, v);
    }
  if (hi <= 0) hi = 1;
  hi *= 1.1;
  const double pw = w - left - right, ph = h - top - bottom;
  auto x = [&](int b) { return left + pw * (b + 0.5) / nbins; };
  auto y = [&](double v) { return top + ph * (1 - v / hi); };
  std::ostringstream o;
  o << "<svg xmlns='http://www.w3.org/2000/svg' width='" << w << "' height='" << h << "' font-size='11'>"
    << "<text x='" << left << "' y='18' font-size='13'>" << title << "</text>"
    << "<line x1='" << left << "' y1='" << top + ph << "' x2='" << left + pw << "' y2='" << top + ph
    << "' stroke='black'/><line x1='" << left << "' y1='" << top << "' x2='" << left << "' y2='" << top + ph
    << "' stroke='black'/>";
  for (int t = 0; t <= 4; ++t) {
    const double v = hi * t / 4;
    o << "<text x='" << left - 5 << "' y='" << y(v) + 4 << "' text-anchor='end'>" << fmt(v, 3) << "</text>";
  }
  for (int b = 0; b < nbins; ++b)
    o << "<text x='" << x(b) << "' y='" << top + ph + 16 << "' text-anchor='middle'>" << range_bins()[size_t(b)].name
      << "</text>";
  for (size_t k = 0; k < sums.size(); ++k) {
    const char* col = colours[k % 6];
    std::string path;
    for (int b = 0; b < nbins; ++b) {
      const double v = find_stat(sums[k].second.bins[size_t(b)], metric).mean;
      if (!std::isfinite(v)) continue;
      path += (path.empty() ? "M" : " L") + fmt(x(b), 1) + " " + fmt(y(v), 1);
      o << "<circle cx='" << fmt(x(b), 1) << "' cy='" << fmt(y(v), 1) << "' r='3' fill='" << col << "'/>";
    }
    o << "<path d='" << path << "' fill='none' stroke='" << col << "' stroke-width='2'/>"
      << "<text x='" << left + pw + 10 << "' y='" << top + 14 * (k + 1) << "' fill='" << col << "'>"
      << html_escape(sums[k].first) << "</text>";
  }
  o << "</svg>\n";
  return o.str();
}

// Pixels with a return (range > 0) of a normalized image, row-major.
std::vector<size_t> returned_pixels(const std::vector<float>& img) {
  std::vector<size_t> px;
  for (size_t i = 0; i < img.size(); ++i)
    if (img[i] > 0.f) px.push_back(i);
  return px;
}

// The points of those pixels.
PointCloud returned_points(const std::vector<float>& img, const SensorProfile& p) {
  const std::vector<float> xyz = unproject_normalized(img.data(), p);
  PointCloud c;
  c.has_intensity = false;
  for (size_t i : returned_pixels(img)) {
    const float* q = xyz.data() + 3 * point_index(p, int(i / p.cols), int(i % p.cols));
    Point pt;
    pt.x = q[0], pt.y = q[1], pt.z = q[2];
    c.points.push_back(pt);
  }
  return c;
}

std::string base64(const uint8_t* data, size_t n) {
  static const char* const abc = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((n + 2) / 3 * 4);
  for (size_t i = 0; i < n; i += 3) {
    const uint32_t v = uint32_t(data[i]) << 16 | (i + 1 < n ? uint32_t(data[i + 1]) << 8 : 0) | (i + 2 < n ? data[i + 2] : 0);
    out += abc[v >> 18 & 63];
    out += abc[v >> 12 & 63];
    out += i + 1 < n ? abc[v >> 6 & 63] : '=';
    out += i + 2 < n ? abc[v & 63] : '=';
  }
  return out;
}

// Positions as int16 centimetres (the viewer's format; +-327 m), base64.
std::string packed_positions(const PointCloud& c) {
  std::vector<int16_t> q;
  q.reserve(3 * c.size());
  auto cm = [](float v) { return int16_t(std::lround(std::clamp(v * 100.f, -32767.f, 32767.f))); };
  for (const Point& p : c.points) q.insert(q.end(), {cm(p.x), cm(p.y), cm(p.z)});
  return base64(reinterpret_cast<const uint8_t*>(q.data()), q.size() * sizeof(int16_t));
}

// The 3D viewer's data of one panel, a script beside index.html (report_viewer.js
// reads window.tulipClouds): truth and prediction points, and per predicted
// point its |error| at that pixel, 0..5 m as 0..255 (no true return: 5 m).
void write_viewer_data(const std::string& path, const std::string& canvas_id, const PointCloud& gt,
                       const PointCloud& pred, const std::vector<float>& pred_norm, const std::vector<float>& gt_norm,
                       float max_range) {
  std::vector<uint8_t> err;
  for (size_t i : returned_pixels(pred_norm)) {
    const float e = gt_norm[i] > 0.f ? std::fabs(pred_norm[i] - gt_norm[i]) * max_range : 5.f;
    err.push_back(uint8_t(std::lround(std::min(e, 5.f) / 5.f * 255.f)));
  }
  std::ostringstream js;
  js << "window.tulipClouds = window.tulipClouds || {};\nwindow.tulipClouds['" << canvas_id << "'] = {extent: "
     << fmt(max_range / 2, 0) << ", gt: '" << packed_positions(gt) << "', pred: '" << packed_positions(pred)
     << "', err: '" << base64(err.data(), err.size()) << "'};\n";
  write_atomic(path, js.str());
}

// Bird's-eye view over ±max_range/2 metres, x to the right, y up.
void write_topdown(const std::string& path, const PointCloud& gt, const PointCloud& pred, float extent_m) {
  const int size = 600;
  std::vector<uint8_t> mask(size_t(size) * size, 0);
  auto mark = [&](const PointCloud& c, uint8_t bit) {
    for (const Point& p : c.points) {
      const int col = int((p.x + extent_m) / (2 * extent_m) * size);
      const int row = int((extent_m - p.y) / (2 * extent_m) * size);
      if (col >= 0 && col < size && row >= 0 && row < size) mask[size_t(row) * size + col] |= bit;
    }
  };
  mark(gt, 1);
  mark(pred, 2);
  const uint8_t colour[4][3] = {{18, 18, 24}, {0, 190, 255}, {255, 140, 0}, {255, 255, 255}};
  std::vector<uint8_t> rgb(size_t(size) * size * 3);
  for (size_t i = 0; i < mask.size(); ++i)
    for (int k = 0; k < 3; ++k) rgb[3 * i + k] = colour[mask[i]][k];
  write_png_rgb(path, size, size, rgb);
}

std::string frame_panel(const std::string& dir, const ReportFrame& f, const ReportInput& in) {
  const SensorProfile& p = in.profile;
  const size_t n = size_t(p.rows) * p.cols;
  if (f.gt_norm.size() != n || f.pred_norm.size() != n)
    throw UsageError("report frame '" + f.name + "': images are not " + std::to_string(p.rows) + " x " +
                     std::to_string(p.cols));
  const std::string id = slug(f.name + "_" + f.method);
  const std::vector<float> pred = prepare_prediction(f.gt_norm.data(), f.pred_norm.data(), p, in.factor, in.mc);
  std::vector<float> gt_m(n), pred_m(n), err_m(n);
  for (size_t i = 0; i < n; ++i) {
    gt_m[i] = f.gt_norm[i] * p.max_range;
    pred_m[i] = pred[i] * p.max_range;
    err_m[i] = std::fabs(pred_m[i] - gt_m[i]);
  }
  // kitti and carla store the lowest beam first: show it at the bottom.
  const bool row0_bottom = p.rows_ascend();
  const float hi = std::min(p.max_range, 60.f);
  write_range_png(dir + "/" + id + "_gt.png", gt_m, p.rows, p.cols, hi, row0_bottom);
  write_range_png(dir + "/" + id + "_pred.png", pred_m, p.rows, p.cols, hi, row0_bottom);
  write_range_png(dir + "/" + id + "_error.png", err_m, p.rows, p.cols, 5.f, row0_bottom);
  const PointCloud gt_pts = returned_points(f.gt_norm, p), pred_pts = returned_points(pred, p);
  write_topdown(dir + "/" + id + "_topdown.png", gt_pts, pred_pts, p.max_range / 2);
  write_scan(dir + "/" + id + "_gt.ply", gt_pts);
  write_scan(dir + "/" + id + "_pred.ply", pred_pts);
  write_viewer_data(dir + "/" + id + "_cloud.js", "v_" + id, gt_pts, pred_pts, pred, f.gt_norm, p.max_range);
  std::ostringstream h;
  h << "<section><h3>" << html_escape(f.name) << " &mdash; " << html_escape(f.method) << "</h3>\n"
    << "<p>ground truth (range, 0&ndash;" << fmt(hi, 0) << " m)</p><img class='range' src='" << id << "_gt.png'>\n"
    << "<p>prediction</p><img class='range' src='" << id << "_pred.png'>\n"
    << "<p>|error| (0&ndash;5 m)</p><img class='range' src='" << id << "_error.png'>\n"
    << "<p>top view &plusmn;" << fmt(p.max_range / 2, 0)
    << " m: <span style='color:#00beff'>truth</span>, <span style='color:#ff8c00'>prediction</span>, both "
       "white</p><img src='"
    << id << "_topdown.png'>\n"
    << "<div class='viewer'><p>3D: drag to turn, shift-drag to pan, wheel to zoom. "
    << "<label><input type='checkbox' class='show-gt' checked> <span style='color:#00beff'>truth</span></label> "
    << "<label><input type='checkbox' class='show-pred' checked> <span style='color:#ff8c00'>prediction</span></label> "
    << "<label><input type='checkbox' class='show-err'> prediction coloured by |error| (blue 0, red &ge; 5 m)</label></p>"
    << "<canvas id='v_" << id << "' class='cloud'></canvas></div><script src='" << id << "_cloud.js'></script>\n"
    << "<p>clouds: <a href='" << id << "_gt.ply'>" << id << "_gt.ply</a>, <a href='" << id << "_pred.ply'>" << id
    << "_pred.ply</a></p></section>\n";
  return h.str();
}

}  // namespace

std::string write_report(const std::string& dir, const ReportInput& in) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw file_error(dir, "cannot create the report directory: " + ec.message());
  std::vector<std::pair<std::string, Summary>> sums;
  for (const auto& [method, frames] : in.methods) sums.emplace_back(method, summarize(frames));

  std::ostringstream h;
  h << "<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>" << html_escape(in.title) << "</title>\n"
    << "<style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse}td,th{border:1px solid "
       "#bbb;padding:3px 8px;text-align:right}img.range{width:100%;max-width:1200px;image-rendering:pixelated}"
       "canvas.cloud{width:100%;max-width:1200px;height:480px;display:block}@media print{div.viewer{display:none}}"
       "</style>\n<script src='three.min.js'></script><script src='report_viewer.js'></script></head><body>\n"
    << "<h1>" << html_escape(in.title) << "</h1>\n"
    << "<p>profile " << html_escape(in.profile.name) << " " << in.profile.rows << " x " << in.profile.cols
    << ", input rows every " << in.factor << ", protocol <b>" << protocol_name(in.protocol) << "</b>"
    << (in.mc ? ", MC dropout" : "") << "; mean &plusmn; std over frames; CD = chamfer distance, IoU/F1 on 0.1 m "
       "voxels.</p>\n<h2>Summary</h2>\n"
    << summary_table(sums, -1);
  const auto& bins = range_bins();
  h << "<h2>By range</h2>\n<p>Pixels binned by their ground-truth range; each bin scores only its pixels.</p>\n"
    << bin_chart(sums, "iou", "IoU vs range (higher is better)")
    << bin_chart(sums, "chamfer_sq_m2", "Chamfer distance (m&sup2;) vs range (lower is better)");
  for (size_t b = 0; b < bins.size(); ++b) h << "<h3>" << bins[b].name << "</h3>\n" << summary_table(sums, int(b));
  if (!in.frames.empty()) h << "<h2>Frames</h2>\n";
  for (const ReportFrame& f : in.frames) h << frame_panel(dir, f, in);
  h << "</body></html>\n";
  write_atomic(dir + "/three.min.js", kThreeJs);
  write_atomic(dir + "/report_viewer.js", kReportViewerJs);
  const std::string path = dir + "/index.html";
  write_atomic(path, h.str());
  return path;
}

}  // namespace tulip
