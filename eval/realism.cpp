#include "eval/realism.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>

#include "eval/baselines.h"
#include "lidar/projection.h"
#include "lidar/scan_io.h"
#include "util/error.h"
#include "util/png.h"

namespace fs = std::filesystem;

namespace tulip {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kRowBin = 0.1;    // m, per-row range histograms (medians)
constexpr double kRangeBin = 5.0;  // m, intensity by range

bool same_edges(const Histogram& a, const Histogram& b) {
  return a.edges == b.edges && !a.counts.empty();
}

// Bin centre: geometric for log bins (their first bin, from 0: half its top).
double centre(const Histogram& h, size_t i) {
  const double a = h.edges[i], b = h.edges[i + 1];
  if (!h.log_scale) return 0.5 * (a + b);
  return a > 0 ? std::sqrt(a * b) : 0.5 * b;
}

double mean_abs_diff(const std::vector<double>& a, const std::vector<double>& b) {
  double sum = 0;
  size_t n = 0;
  for (size_t i = 0; i < a.size() && i < b.size(); ++i)
    if (std::isfinite(a[i]) && std::isfinite(b[i])) sum += std::fabs(a[i] - b[i]), ++n;
  return n ? sum / double(n) : kNaN;
}

double finite_mean(const std::vector<double>& v) {
  double sum = 0;
  size_t n = 0;
  for (double x : v)
    if (std::isfinite(x)) sum += x, ++n;
  return n ? sum / double(n) : kNaN;
}

double median_of(const Histogram& h) {
  const double total = h.total();
  if (total <= 0) return kNaN;
  double acc = 0;
  for (size_t i = 0; i < h.counts.size(); ++i) {
    if (acc + h.counts[i] >= 0.5 * total && h.counts[i] > 0)
      return h.edges[i] + (h.edges[i + 1] - h.edges[i]) * (0.5 * total - acc) / h.counts[i];
    acc += h.counts[i];
  }
  return h.edges.back();
}

// Along one line of `n` pixels at stride `step`: |second differences| where three return.
void add_roughness(const float* r, int n, size_t step, Histogram& h) {
  for (int i = 1; i + 1 < n; ++i) {
    const float a = r[(i - 1) * step], b = r[i * step], c = r[(i + 1) * step];
    if (a > 0.f && b > 0.f && c > 0.f) h.add(std::fabs(double(a) - 2.0 * b + c));
  }
}

// Runs of empty pixels along a row, each adding its length to its log2 bin.
void add_gaps(const float* r, int n, Histogram& h) {
  int run = 0;
  for (int i = 0; i <= n; ++i) {
    if (i < n && !(r[i] > 0.f)) {
      ++run;
      continue;
    }
    if (run > 0) h.add(double(run), double(run));
    run = 0;
  }
}

void add_edges(const float* r, int n, const RealismOptions& o, ImageStats& s) {
  for (int u = 2; u + 2 < n; ++u) {
    const float a = r[u - 2], l = r[u - 1], m = r[u], rr = r[u + 1], b = r[u + 2];
    if (!(a > 0.f && l > 0.f && m > 0.f && rr > 0.f && b > 0.f)) continue;
    const float near = std::min(l, rr), far = std::max(l, rr), jump = far - near;
    if (jump <= o.edge_jump_m) continue;
    if (std::fabs(a - l) >= o.side_flatness * jump || std::fabs(b - rr) >= o.side_flatness * jump) continue;
    s.edges += 1;
    const float margin = o.mixed_margin * jump;
    if (m > near + margin && m < far - margin) s.mixed += 1;
  }
}

// What upsampling rows 0, 4, 8, ... bilinearly misses at the returns.
void add_bilinear(const RangeImage& img, ImageStats& s) {
  if (img.rows % 4 != 0 || img.rows < 8) return;
  std::vector<float> low;
  for (int v = 0; v < img.rows; v += 4)
    low.insert(low.end(), img.range.begin() + long(v) * img.cols, img.range.begin() + long(v + 1) * img.cols);
  const std::vector<float> up = upsample_rows(low, img.rows / 4, img.cols, 4, Interp::Bilinear);
  for (size_t i = 0; i < img.size(); ++i)
    if (img.range[i] > 0.f)
      s.bilinear_error += std::fabs(double(up[i]) - img.range[i]), s.bilinear_pixels += 1;
}

}  // namespace

void Histogram::add(double x, double weight) {
  if (counts.empty() || !std::isfinite(x)) return;
  const auto it = std::upper_bound(edges.begin(), edges.end(), x);
  const long i = std::clamp(long(it - edges.begin()) - 1, 0L, long(counts.size()) - 1);
  counts[size_t(i)] += weight;
}

double Histogram::total() const {
  double t = 0;
  for (double c : counts) t += c;
  return t;
}

double Histogram::mean() const {
  const double t = total();
  if (t <= 0) return kNaN;
  double m = 0;
  for (size_t i = 0; i < counts.size(); ++i) m += counts[i] * centre(*this, i);
  return m / t;
}

Histogram linear_histogram(double lo, double hi, int bins) {
  Histogram h;
  bins = std::max(bins, 1);
  for (int i = 0; i <= bins; ++i) h.edges.push_back(lo + (hi - lo) * i / bins);
  h.counts.assign(size_t(bins), 0.0);
  return h;
}

Histogram log_histogram(double lo, double hi, int per_decade) {
  Histogram h;
  h.log_scale = true;
  h.edges.push_back(0.0);
  const int n = std::max(1, int(std::lround(std::log10(hi / lo) * per_decade)));
  for (int i = 0; i <= n; ++i) h.edges.push_back(lo * std::pow(10.0, double(i) / per_decade));
  h.counts.assign(h.edges.size() - 1, 0.0);
  return h;
}

ImageStats make_image_stats(int rows, int cols, const RealismOptions& o) {
  ImageStats s;
  s.rows = rows, s.cols = cols;
  s.row_returns.assign(size_t(rows), 0.0);
  s.row_intensity_sum.assign(size_t(rows), 0.0);
  s.row_range.assign(size_t(rows),
                     linear_histogram(0, o.range_max_m, int(std::ceil(o.range_max_m / kRowBin))));
  s.range = linear_histogram(0, o.range_max_m, int(std::ceil(o.range_max_m / o.range_bin_m)));
  s.range_bin_returns.assign(size_t(std::ceil(o.range_max_m / kRangeBin)), 0.0);
  s.range_bin_intensity_sum = s.range_bin_returns;
  s.intensity = linear_histogram(0, 1, o.intensity_bins);
  s.rough_vertical = log_histogram(1e-3, 10, 4);
  s.rough_horizontal = log_histogram(1e-3, 10, 4);
  s.gaps.edges.push_back(1);
  for (int e = 1; (1 << (e - 1)) <= std::max(cols, 1); ++e) s.gaps.edges.push_back(double(1 << e));
  s.gaps.counts.assign(s.gaps.edges.size() - 1, 0.0);
  return s;
}

void accumulate(ImageStats& s, const RangeImage& img, const RealismOptions& o) {
  if (img.rows != s.rows || img.cols != s.cols)
    throw DataError("range image is " + std::to_string(img.rows) + " x " + std::to_string(img.cols) +
                    ", the set's " + std::to_string(s.rows) + " x " + std::to_string(s.cols));
  const bool has_intensity = img.intensity.size() == img.size();
  for (int v = 0; v < img.rows; ++v) {
    const float* r = img.range.data() + size_t(v) * img.cols;
    for (int u = 0; u < img.cols; ++u) {
      if (!(r[u] > 0.f)) continue;
      const double in = has_intensity ? img.intensity[size_t(v) * img.cols + u] : 0.0;
      s.row_returns[size_t(v)] += 1;
      s.row_intensity_sum[size_t(v)] += in;
      s.row_range[size_t(v)].add(r[u]);
      s.range.add(r[u]);
      s.intensity.add(in);
      const size_t b = std::min(s.range_bin_returns.size() - 1, size_t(r[u] / kRangeBin));
      s.range_bin_returns[b] += 1, s.range_bin_intensity_sum[b] += in;
    }
    add_roughness(r, img.cols, 1, s.rough_horizontal);
    add_gaps(r, img.cols, s.gaps);
    add_edges(r, img.cols, o, s);
  }
  for (int u = 0; u < img.cols; ++u)
    add_roughness(img.range.data() + u, img.rows, size_t(img.cols), s.rough_vertical);
  add_bilinear(img, s);
  ++s.images;
}

ImageStats image_stats(const std::vector<RangeImage>& images, const RealismOptions& o) {
  if (images.empty()) throw UsageError("no images to take statistics of");
  ImageStats s = make_image_stats(images[0].rows, images[0].cols, o);
  for (const RangeImage& img : images) accumulate(s, img, o);
  return s;
}

double return_fraction(const ImageStats& s) {
  double n = 0;
  for (double x : s.row_returns) n += x;
  const double pixels = double(s.images) * s.rows * s.cols;
  return pixels > 0 ? n / pixels : kNaN;
}

std::vector<double> row_return_fraction(const ImageStats& s) {
  std::vector<double> f(s.row_returns.size(), kNaN);
  for (size_t v = 0; v < f.size() && s.images > 0; ++v) f[v] = s.row_returns[v] / (double(s.images) * s.cols);
  return f;
}

std::vector<double> row_median_range(const ImageStats& s) {
  std::vector<double> m;
  for (const Histogram& h : s.row_range) m.push_back(median_of(h));
  return m;
}

std::vector<double> row_mean_intensity(const ImageStats& s) {
  std::vector<double> m(s.row_returns.size(), kNaN);
  for (size_t v = 0; v < m.size(); ++v)
    if (s.row_returns[v] > 0) m[v] = s.row_intensity_sum[v] / s.row_returns[v];
  return m;
}

std::vector<double> intensity_by_range(const ImageStats& s) {
  std::vector<double> m(s.range_bin_returns.size(), kNaN);
  for (size_t b = 0; b < m.size(); ++b)
    if (s.range_bin_returns[b] > 0) m[b] = s.range_bin_intensity_sum[b] / s.range_bin_returns[b];
  return m;
}

double edge_density(const ImageStats& s) {
  double n = 0;
  for (double x : s.row_returns) n += x;
  return n > 0 ? s.edges / n : kNaN;
}

double mixed_fraction(const ImageStats& s) {
  return s.edges > 0 ? s.mixed / s.edges : kNaN;
}

double bilinear_mae(const ImageStats& s) {
  return s.bilinear_pixels > 0 ? s.bilinear_error / s.bilinear_pixels : kNaN;
}

double wasserstein1(const Histogram& a, const Histogram& b) {
  const double ta = a.total(), tb = b.total();
  if (!same_edges(a, b) || ta <= 0 || tb <= 0) return kNaN;
  double ca = 0, cb = 0, w = 0;  // integral of |CDF_a - CDF_b|
  for (size_t i = 0; i + 1 < a.counts.size(); ++i) {
    ca += a.counts[i] / ta, cb += b.counts[i] / tb;
    w += std::fabs(ca - cb) * (centre(a, i + 1) - centre(a, i));
  }
  return w;
}

double jensen_shannon(const Histogram& a, const Histogram& b) {
  const double ta = a.total(), tb = b.total();
  if (!same_edges(a, b) || ta <= 0 || tb <= 0) return kNaN;
  double js = 0;
  for (size_t i = 0; i < a.counts.size(); ++i) {
    const double p = a.counts[i] / ta, q = b.counts[i] / tb, m = 0.5 * (p + q);
    if (p > 0) js += 0.5 * p * std::log2(p / m);
    if (q > 0) js += 0.5 * q * std::log2(q / m);
  }
  return std::max(0.0, js);
}

}  // namespace tulip

// ---- the report ----
namespace tulip {
namespace {

double relative(double d, double ref) {
  return std::isfinite(ref) && ref > 0 ? d / ref : kNaN;
}

int rows_below(const std::vector<double>& f, double level) {
  int n = 0;
  for (double x : f) n += x < level;
  return n;
}

double histogram_median(const Histogram& h) {
  return median_of(h);
}

RealismRow row(const char* name, const char* measure, double real, double sim, double distance,
               double score) {
  RealismRow r;
  r.name = name, r.measure = measure, r.real = real, r.sim = sim, r.distance = distance, r.score = score;
  r.floor = kNaN;
  return r;
}

// The per-row and scalar statistics of `a` (real) against `b`.
void curve_rows(const ImageStats& a, const ImageStats& b, std::vector<RealismRow>& out) {
  const double fa = return_fraction(a), fb = return_fraction(b);
  out.push_back(row("return fraction", "|difference|", fa, fb, std::fabs(fa - fb), std::fabs(fa - fb)));
  const auto ra = row_return_fraction(a), rb = row_return_fraction(b);
  const double dr = mean_abs_diff(ra, rb);
  out.push_back(row("rows with < 50% returns", "mean |diff| of per-row fractions", rows_below(ra, 0.5),
                    rows_below(rb, 0.5), dr, dr));
  const auto ma = row_median_range(a), mb = row_median_range(b);
  const double dm = mean_abs_diff(ma, mb), mean_ma = finite_mean(ma);
  out.push_back(row("per-row median range (m)", "mean |diff| over rows (m)", mean_ma, finite_mean(mb), dm,
                    relative(dm, mean_ma)));
  const auto ia = row_mean_intensity(a), ib = row_mean_intensity(b);
  const double di = mean_abs_diff(ia, ib), mean_ia = finite_mean(ia);
  out.push_back(row("per-row mean intensity", "mean |diff| over rows", mean_ia, finite_mean(ib), di,
                    relative(di, mean_ia)));
  const auto ga = intensity_by_range(a), gb = intensity_by_range(b);
  const double dg = mean_abs_diff(ga, gb), mean_ga = finite_mean(ga);
  out.push_back(row("intensity by 5 m of range", "mean |diff| over range bins", mean_ga, finite_mean(gb), dg,
                    relative(dg, mean_ga)));
}

void histogram_rows(const ImageStats& a, const ImageStats& b, std::vector<RealismRow>& out) {
  const double wr = wasserstein1(a.range, b.range), wi = wasserstein1(a.intensity, b.intensity);
  out.push_back(row("mean range (m)", "Wasserstein-1 of histograms (m)", a.range.mean(), b.range.mean(), wr,
                    relative(wr, a.range.mean())));
  out.push_back(row("mean intensity", "Wasserstein-1 of histograms", a.intensity.mean(), b.intensity.mean(),
                    wi, relative(wi, a.intensity.mean())));
  const double jv = jensen_shannon(a.rough_vertical, b.rough_vertical);
  const double jh = jensen_shannon(a.rough_horizontal, b.rough_horizontal);
  const double jg = jensen_shannon(a.gaps, b.gaps);
  out.push_back(row("vertical roughness, median (m)", "Jensen-Shannon (bits)",
                    histogram_median(a.rough_vertical), histogram_median(b.rough_vertical), jv, jv));
  out.push_back(row("horizontal roughness, median (m)", "Jensen-Shannon (bits)",
                    histogram_median(a.rough_horizontal), histogram_median(b.rough_horizontal), jh, jh));
  out.push_back(row("no-return gap, median (px)", "Jensen-Shannon (bits)", histogram_median(a.gaps),
                    histogram_median(b.gaps), jg, jg));
}

void structure_rows(const ImageStats& a, const ImageStats& b, std::vector<RealismRow>& out) {
  const double ea = 1000 * edge_density(a), eb = 1000 * edge_density(b), xa = mixed_fraction(a),
               xb = mixed_fraction(b);
  out.push_back(row("depth edges per 1000 returns", "|difference|", ea, eb, std::fabs(ea - eb),
                    relative(std::fabs(ea - eb), ea)));
  out.push_back(row("mixed pixels at depth edges", "|difference| of fractions", xa, xb, std::fabs(xa - xb),
                    std::fabs(xa - xb)));
  const double ba = bilinear_mae(a), bb = bilinear_mae(b);
  out.push_back(row("bilinear 4x error at returns (m)", "|difference| (m)", ba, bb, std::fabs(ba - bb),
                    relative(std::fabs(ba - bb), ba)));
}

std::vector<RealismRow> compare_stats(const ImageStats& real, const ImageStats& sim) {
  std::vector<RealismRow> out;
  curve_rows(real, sim, out);
  histogram_rows(real, sim, out);
  structure_rows(real, sim, out);
  return out;
}

double mean_score(const std::vector<RealismRow>& rows, bool floor) {
  std::vector<double> v;
  for (const RealismRow& r : rows) v.push_back(floor ? r.floor : r.score);
  return finite_mean(v);
}

}  // namespace

RealismReport compare_realism(const std::vector<RangeImage>& real, const std::vector<RangeImage>& sim,
                              const RealismOptions& o) {
  if (real.empty()) throw UsageError("realism: the real set has no images");
  if (sim.empty()) throw UsageError("realism: the simulated set has no images");
  RealismReport r;
  r.rows = real[0].rows, r.cols = real[0].cols;
  r.real_images = real.size(), r.sim_images = sim.size();
  r.real = image_stats(real, o);
  r.sim = make_image_stats(r.rows, r.cols, o);
  for (const RangeImage& img : sim) accumulate(r.sim, img, o);
  r.stats = compare_stats(r.real, r.sim);
  if (real.size() >= 2) {  // even vs odd real images: how far two real sets lie apart
    ImageStats h0 = make_image_stats(r.rows, r.cols, o), h1 = h0;
    for (size_t i = 0; i < real.size(); ++i) accumulate(i % 2 ? h1 : h0, real[i], o);
    const std::vector<RealismRow> floor = compare_stats(h0, h1);
    for (size_t k = 0; k < r.stats.size(); ++k) r.stats[k].floor = floor[k].distance;
  }
  r.summary = mean_score(r.stats, false);
  return r;
}

std::string realism_table(const RealismReport& r) {
  auto num = [](double x) {
    char b[32];
    if (!std::isfinite(x)) return std::string("-");
    std::snprintf(b, sizeof b, std::fabs(x) >= 100 ? "%.1f" : std::fabs(x) >= 1 ? "%.3f" : "%.4f", x);
    return std::string(b);
  };
  std::string t;
  char line[256];
  std::snprintf(line, sizeof line, "realism: %zu real vs %zu simulated images, %d x %d\n", r.real_images,
                r.sim_images, r.rows, r.cols);
  t += line;
  std::snprintf(line, sizeof line, "%-34s %9s %9s %9s %9s %7s  %s\n", "statistic", "real", "sim", "distance",
                "real/real", "score", "distance measure");
  t += line;
  for (const RealismRow& s : r.stats) {
    std::snprintf(line, sizeof line, "%-34s %9s %9s %9s %9s %7s  %s\n", s.name.c_str(), num(s.real).c_str(),
                  num(s.sim).c_str(), num(s.distance).c_str(), num(s.floor).c_str(), num(s.score).c_str(),
                  s.measure.c_str());
    t += line;
  }
  std::snprintf(line, sizeof line, "summary (mean score, 0 = alike): %s\n", num(r.summary).c_str());
  t += line;
  return t;
}

namespace {
nlohmann::json value(double v) {
  return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
}

nlohmann::json values(const std::vector<double>& v) {
  nlohmann::json j = nlohmann::json::array();
  for (double x : v) j.push_back(value(x));
  return j;
}

nlohmann::json curves(const ImageStats& s) {
  return {{"images", s.images},
          {"returns", values(row_return_fraction(s))},
          {"median_range", values(row_median_range(s))},
          {"intensity", values(row_mean_intensity(s))},
          {"intensity_by_5m", values(intensity_by_range(s))}};
}

nlohmann::json histogram_pair(const Histogram& a, const Histogram& b) {
  return {{"edges", a.edges}, {"real", a.counts}, {"sim", b.counts}};
}
}  // namespace

nlohmann::json realism_json(const RealismReport& r) {
  nlohmann::json stats = nlohmann::json::array();
  for (const RealismRow& s : r.stats)
    stats.push_back({{"name", s.name},
                     {"measure", s.measure},
                     {"real", value(s.real)},
                     {"sim", value(s.sim)},
                     {"distance", value(s.distance)},
                     {"real_vs_real", value(s.floor)},
                     {"score", value(s.score)}});
  const ImageStats &a = r.real, &b = r.sim;
  return {{"rows", r.rows},
          {"cols", r.cols},
          {"real_images", r.real_images},
          {"sim_images", r.sim_images},
          {"summary", value(r.summary)},
          {"stats", stats},
          {"per_row", {{"real", curves(a)}, {"sim", curves(b)}}},
          {"histograms",
           {{"range_m", histogram_pair(a.range, b.range)},
            {"intensity", histogram_pair(a.intensity, b.intensity)},
            {"roughness_vertical_m", histogram_pair(a.rough_vertical, b.rough_vertical)},
            {"roughness_horizontal_m", histogram_pair(a.rough_horizontal, b.rough_horizontal)},
            {"gap_length_px", histogram_pair(a.gaps, b.gaps)}}}};
}

}  // namespace tulip

// ---- the picture ----
namespace tulip {
namespace {

constexpr int kPanelW = 320, kPanelH = 180, kTitleH = 18, kPad = 6;
const uint8_t kRealColour[3] = {50, 140, 230}, kSimColour[3] = {240, 130, 30};

struct Canvas {
  int w, h;
  std::vector<uint8_t> rgb;
  Canvas(int w_, int h_) : w(w_), h(h_), rgb(size_t(w_) * h_ * 3, 255) {}
  void fill(int x0, int y0, int x1, int y1, const uint8_t c[3]) {
    for (int y = std::max(0, y0); y < std::min(h, y1); ++y)
      for (int x = std::max(0, x0); x < std::min(w, x1); ++x)
        std::copy(c, c + 3, &rgb[(size_t(y) * w + x) * 3]);
  }
};

// A 3 x 5 pixel font, enough for the panel titles ('#' = ink).
const char* glyph(char c) {
  static const char* const letters[26] = {
      ".#.#.#####.##.#", "##.#.###.#.###.", ".###..#..#...##", "##.#.##.##.###.", "####..##.#..###",
      "####..##.#..#..", ".###..#.##.#.##", "#.##.#####.##.#", "###.#..#..#.###", "..#..#..##.#.#.",
      "#.##.###.#.##.#", "#..#..#..#..###", "#.########.##.#", "##.#.##.##.##.#", ".#.#.##.##.#.#.",
      "##.#.###.#..#..", ".#.#.##.###..##", "##.#.###.#.##.#", ".###...#...###.", "###.#..#..#..#.",
      "#.##.##.##.####", "#.##.##.##.#.#.", "#.##.########.#", "#.##.#.#.#.##.#", "#.##.#.#..#..#.",
      "###..#.#.#..###"};
  static const char* const digits[10] = {
      "####.##.##.####", ".#.##..#..#.###", "##...#.#.#..###", "##...#.#...###.", "#.##.####..#..#",
      "####..##...###.", ".###..####.####", "###..#.#..#..#.", "####.#####.####", "####.####..###."};
  if (c >= 'a' && c <= 'z') c = char(c - 'a' + 'A');
  if (c >= 'A' && c <= 'Z') return letters[c - 'A'];
  if (c >= '0' && c <= '9') return digits[c - '0'];
  if (c == '-') return "......###......";
  if (c == '.') return ".............#.";
  if (c == '/') return "..#..#.#.#..#..";
  return "...............";
}

void text(Canvas& cv, int x, int y, const std::string& s, const uint8_t c[3], int scale = 2) {
  for (char ch : s) {
    const char* g = glyph(ch);
    for (int k = 0; k < 15 && g[k]; ++k)
      if (g[k] == '#')
        cv.fill(x + (k % 3) * scale, y + (k / 3) * scale, x + (k % 3 + 1) * scale, y + (k / 3 + 1) * scale,
                c);
    x += 4 * scale;
  }
}

// Paired bars (real left, simulated right) of two series on one panel, scaled to `top`.
void bars(Canvas& cv, int px, int py, const std::vector<double>& a, const std::vector<double>& b, double top,
          const std::string& title) {
  static const uint8_t ink[3] = {40, 40, 40}, frame[3] = {200, 200, 200};
  text(cv, px + kPad, py + 3, title, ink);
  const int x0 = px + kPad, y0 = py + kTitleH, w = kPanelW - 2 * kPad, h = kPanelH - kTitleH - kPad;
  cv.fill(x0, y0 + h, x0 + w, y0 + h + 1, frame);
  const size_t n = std::max(a.size(), b.size());
  if (n == 0 || !(top > 0)) return;
  const double slot = double(w) / double(n);
  for (size_t i = 0; i < n; ++i) {
    for (int k = 0; k < 2; ++k) {
      const std::vector<double>& v = k == 0 ? a : b;
      if (i >= v.size() || !std::isfinite(v[i])) continue;
      const int bh = int(std::lround(std::clamp(v[i] / top, 0.0, 1.0) * h));
      const int bx0 = x0 + int(i * slot + k * slot / 2),
                bx1 = std::max(bx0 + 1, x0 + int(i * slot + (k + 1) * slot / 2));
      cv.fill(bx0, y0 + h - bh, bx1, y0 + h, k == 0 ? kRealColour : kSimColour);
    }
  }
}

double top_of(const std::vector<double>& a, const std::vector<double>& b) {
  double t = 0;
  for (const auto* v : {&a, &b})
    for (double x : *v)
      if (std::isfinite(x)) t = std::max(t, x);
  return t;
}

std::vector<double> normalized(const Histogram& h) {
  std::vector<double> v = h.counts;
  const double t = h.total();
  for (double& x : v) x = t > 0 ? x / t : 0.0;
  return v;
}

void curve_panel(Canvas& cv, int k, const std::vector<double>& a, const std::vector<double>& b, bool unit,
                 const std::string& title) {
  bars(cv, (k % 3) * kPanelW, (k / 3) * kPanelH, a, b, unit ? 1.0 : top_of(a, b), title);
}

void histogram_panel(Canvas& cv, int k, const Histogram& a, const Histogram& b, const std::string& title) {
  const std::vector<double> na = normalized(a), nb = normalized(b);
  bars(cv, (k % 3) * kPanelW, (k / 3) * kPanelH, na, nb, top_of(na, nb), title);
}

}  // namespace

void write_realism_png(const std::string& path, const RealismReport& r) {
  Canvas cv(3 * kPanelW, 3 * kPanelH + 16);
  const ImageStats &a = r.real, &b = r.sim;
  curve_panel(cv, 0, row_return_fraction(a), row_return_fraction(b), true, "returns per row 0-1");
  curve_panel(cv, 1, row_median_range(a), row_median_range(b), false, "median range per row");
  curve_panel(cv, 2, row_mean_intensity(a), row_mean_intensity(b), false, "intensity per row");
  histogram_panel(cv, 3, a.range, b.range, "range 0-120 m");
  histogram_panel(cv, 4, a.intensity, b.intensity, "intensity 0-1");
  curve_panel(cv, 5, intensity_by_range(a), intensity_by_range(b), false, "intensity by range 0-120 m");
  histogram_panel(cv, 6, a.rough_vertical, b.rough_vertical, "vert roughness 1mm-10m");
  histogram_panel(cv, 7, a.rough_horizontal, b.rough_horizontal, "horiz roughness 1mm-10m");
  histogram_panel(cv, 8, a.gaps, b.gaps, "gap length px 1-1024");
  const int y = 3 * kPanelH + 2;
  cv.fill(kPad, y, kPad + 20, y + 10, kRealColour);
  text(cv, kPad + 26, y, "real", kRealColour);
  cv.fill(kPad + 80, y, kPad + 100, y + 10, kSimColour);
  text(cv, kPad + 106, y, "simulated", kSimColour);
  write_png_rgb(path, cv.w, cv.h, cv.rgb);
}

// ---- folders ----
namespace {

std::vector<fs::path> scan_files(const fs::path& dir) {
  std::vector<fs::path> files;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec))
    if (e.is_regular_file(ec) && format_from_extension(e.path().string()) != ScanFormat::Unknown)
      files.push_back(e.path());
  std::sort(files.begin(), files.end());
  return files;
}

RangeImage read_one(const std::string& f, const SensorProfile& p) {
  RangeImage img = is_range_image_file(f) ? read_range_image(f) : project(read_scan(f), p);
  if (img.rows != p.rows || img.cols != p.cols)
    throw file_error(f, "range image is " + std::to_string(img.rows) + " x " + std::to_string(img.cols) +
                            ", profile " + p.name + " is " + std::to_string(p.rows) + " x " +
                            std::to_string(p.cols));
  if (img.intensity.size() != img.size()) img.intensity.assign(img.size(), 0.f);
  return img;
}

}  // namespace

std::vector<RangeImage> read_image_folder(const std::string& dir, const SensorProfile& p, size_t limit) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw file_error(dir, "not a folder");
  std::vector<fs::path> files;
  const fs::path root(dir);
  if (fs::is_directory(root / "train", ec) || fs::is_directory(root / "val", ec)) {
    for (const char* split : {"train", "val"}) {
      const std::vector<fs::path> part = scan_files(root / split);
      files.insert(files.end(), part.begin(), part.end());
    }
  } else {
    files = scan_files(root);
  }
  if (files.empty())
    throw file_error(dir, "no scans or range images (.bin .pcd .ply .npy .rimg) in the folder");
  if (limit > 0 && files.size() > limit) files.resize(limit);
  std::vector<RangeImage> images;
  for (const fs::path& f : files) images.push_back(read_one(f.string(), p));
  return images;
}

}  // namespace tulip
