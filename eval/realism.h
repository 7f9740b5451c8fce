// How much a set of (simulated) range images looks like a set of real ones:
// statistics of each set and one distance per statistic.
//
// Images are of one profile, H x W, range in metres (0 = no return) and
// intensity. Statistics (over all images of a set):
//   return fraction       pixels with a return
//   per-row returns       that fraction per image row
//   per-row median range  median range of a row's returns (rows with returns in both sets)
//   per-row intensity     mean intensity of a row's returns
//   range / intensity     histograms of the returns' range (m) and intensity
//   intensity by range    mean intensity of the returns in each 5 m range bin
//   bilinear 4x error     mean |bilinear from rows 0, 4, 8, ... - range| over
//                         the returns: how hard the images are to upsample
//   vertical / horizontal roughness: |r[i-1] - 2 r[i] + r[i+1]| along a column /
//                         a row, where the three pixels return; log-spaced bins
//                         from 1 mm to 10 m (surface noise up to depth edges)
//   no-return gaps        lengths of runs of empty pixels along a row,
//                         weighted by pixels, bins 1, 2-3, 4-7, ... (dropouts vs sky)
//   depth edges           per return: pixels u whose horizontal neighbours
//                         differ by more than edge_jump_m with flat sides
//                         (|r[u-2] - r[u-1]| and |r[u+2] - r[u+1]| below
//                         side_flatness x the jump; five returns)
//   mixed pixels          among depth edges, the fraction whose range lies
//                         strictly inside the jump, more than mixed_margin x
//                         the jump from both sides (a beam split between
//                         foreground and background). A clean step counts as
//                         two edges (the last pixel on each side), a step
//                         with one pixel between as one, mixed.
// Distances: |difference| of fractions; mean |difference| over rows of per-row
// curves; Wasserstein-1 (earth mover's, in the statistic's unit) of the range
// and intensity histograms; Jensen-Shannon divergence (base 2, 0..1) of the
// roughness and gap histograms. Each distance also gets a unitless score
// (relative ones divided by the real set's value) and the summary is the mean
// score. With two or more real images the real set is split in halves (even /
// odd images) and the halves' distance is reported as the noise floor.
#pragma once
#include <cstddef>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "lidar/point_cloud.h"
#include "lidar/profile.h"

namespace tulip {

struct RealismOptions {
  float range_max_m = 120.f;  // range histogram [0, range_max_m)
  float range_bin_m = 2.f;
  int intensity_bins = 20;     // over [0, 1]
  float edge_jump_m = 1.f;     // depth edge: neighbours differ by more than this
  float side_flatness = 0.1f;  // x jump
  float mixed_margin = 0.1f;   // x jump
};

// Bins given by edges; values outside go to the first / last bin.
struct Histogram {
  std::vector<double> edges;   // size n + 1, increasing
  std::vector<double> counts;  // size n
  bool log_scale = false;      // bin centres geometric (log_histogram)
  void add(double x, double weight = 1.0);
  double total() const;
  double mean() const;  // of bin centres (geometric for log bins), NaN when empty
};
Histogram linear_histogram(double lo, double hi, int bins);
Histogram log_histogram(double lo, double hi, int bins_per_decade);  // edges 0, lo, ..., hi

// Accumulators of one set of images.
struct ImageStats {
  int rows = 0, cols = 0;
  size_t images = 0;
  std::vector<double> row_returns, row_intensity_sum;              // per row, summed over images
  std::vector<Histogram> row_range;                                // per row, 0.1 m bins (medians)
  std::vector<double> range_bin_returns, range_bin_intensity_sum;  // per 5 m of range
  Histogram range, intensity, rough_vertical, rough_horizontal, gaps;
  double edges = 0, mixed = 0;
  double bilinear_error = 0, bilinear_pixels = 0;  // rows % 4 == 0 only
};
ImageStats make_image_stats(int rows, int cols, const RealismOptions& opt = {});
// Adds one image; DataError when its size differs from the stats'.
void accumulate(ImageStats& s, const RangeImage& img, const RealismOptions& opt = {});
ImageStats image_stats(const std::vector<RangeImage>& images, const RealismOptions& opt = {});

double return_fraction(const ImageStats& s);
std::vector<double> row_return_fraction(const ImageStats& s);
std::vector<double> row_median_range(const ImageStats& s);    // NaN for rows without returns
std::vector<double> row_mean_intensity(const ImageStats& s);  // NaN for rows without returns
std::vector<double> intensity_by_range(const ImageStats& s);  // per 5 m bin, NaN without returns
double edge_density(const ImageStats& s);                     // depth edges per return
double mixed_fraction(const ImageStats& s);                   // NaN without edges
double bilinear_mae(const ImageStats& s);                     // m; NaN when not measured

// Distances between histograms (each normalized to sum 1; NaN if either is empty).
double wasserstein1(const Histogram& a, const Histogram& b);  // in the bin edges' unit (linear bins)
double jensen_shannon(const Histogram& a, const Histogram& b);

struct RealismRow {
  std::string name, measure;  // measure: how `distance` is computed
  double real = 0, sim = 0;   // a summary value of the statistic per set
  double distance = 0;
  double floor = 0;  // the same distance between the real halves (NaN without)
  double score = 0;  // unitless
};

struct RealismReport {
  int rows = 0, cols = 0;
  size_t real_images = 0, sim_images = 0;
  std::vector<RealismRow> stats;
  double summary = 0;  // mean score
  ImageStats real, sim;
};

// UsageError when a set is empty; DataError when sizes differ.
RealismReport compare_realism(const std::vector<RangeImage>& real, const std::vector<RangeImage>& sim,
                              const RealismOptions& opt = {});

std::string realism_table(const RealismReport& r);    // fixed-width text
nlohmann::json realism_json(const RealismReport& r);  // table + per-row curves + histograms
// Panels (real blue, simulated orange): per-row returns, per-row median range,
// per-row intensity, range, intensity, intensity by range, vertical and
// horizontal roughness, gaps.
void write_realism_png(const std::string& path, const RealismReport& r);

// The scans or range images of a folder, in name order: DIR/*, or DIR/train/*
// then DIR/val/* when those exist. Point clouds (.bin .pcd .ply, .npy N x 3|4)
// go through project() with `profile`; range images (.npy H x W [x 2], .rimg)
// must have its size. At most `limit` files when > 0. DataError naming the
// folder (missing, no scans) or the file (unreadable, wrong size).
std::vector<RangeImage> read_image_folder(const std::string& dir, const SensorProfile& profile,
                                          size_t limit = 0);

}  // namespace tulip
