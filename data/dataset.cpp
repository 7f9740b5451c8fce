#include "data/dataset.h"

#include <algorithm>
#include <filesystem>
#include <system_error>

#include "lidar/scan_io.h"
#include "util/error.h"

namespace fs = std::filesystem;

namespace tulip {
namespace {

const std::vector<std::string> kCarlaTrain = {"Town01", "Town02", "Town03", "Town04", "Town05", "Town06"};
const std::vector<std::string> kCarlaVal = {"Town07", "Town10HD"};

bool is_dir(const fs::path& p) {
  std::error_code ec;
  return fs::is_directory(p, ec);
}

// Sorted names of the regular files in `dir` ending in `ext` (hidden ones skipped).
std::vector<std::string> files_in(const fs::path& dir, const std::string& ext) {
  if (!is_dir(dir)) throw file_error(dir.string(), "no such folder");
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    std::string n = e.path().filename().string();
    if (n.empty() || n[0] == '.' || e.path().extension() != ext) continue;
    if (e.is_regular_file(ec)) names.push_back(n);
  }
  if (ec) throw file_error(dir.string(), "cannot list folder: " + ec.message());
  std::sort(names.begin(), names.end());
  return names;
}

std::string join(const std::vector<std::string>& v, const std::string& sep) {
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) s += (i ? sep : "") + v[i];
  return s;
}

Layout detect_layout(const fs::path& root) {
  if (!is_dir(root)) throw file_error(root.string(), "no such folder");
  if (is_dir(root / "train") || is_dir(root / "val")) return Layout::Reference;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(root, ec))
    if (e.is_directory(ec) && e.path().filename().string().rfind("Town", 0) == 0) return Layout::Carla;
  throw file_error(root.string(), "not a dataset: no train/ or val/ folder (reference layout) and no Town*/ folder (CARLA layout)");
}

// (name, path) of one split at one resolution.
struct Listed {
  std::vector<std::string> names, paths;
};

Listed list_reference(const fs::path& root, Split split) {
  fs::path dir = root / split_name(split);
  Listed out;
  for (const auto& n : files_in(dir, ".npy")) {
    out.names.push_back(n);
    out.paths.push_back((dir / n).string());
  }
  if (out.names.empty()) throw file_error(dir.string(), "no .npy files");
  return out;
}

Listed list_carla(const fs::path& root, Split split, int rows, int cols) {
  const auto& towns = split == Split::Train ? kCarlaTrain : kCarlaVal;
  const std::string res = std::to_string(rows) + "_" + std::to_string(cols);
  Listed out;
  std::vector<std::string> searched;
  for (const auto& town : towns) {
    if (!is_dir(root / town)) continue;
    fs::path dir = root / town / res;
    if (!is_dir(dir)) {
      std::vector<std::string> have;
      std::error_code ec;
      for (const auto& e : fs::directory_iterator(root / town, ec))
        if (e.is_directory(ec)) have.push_back(e.path().filename().string());
      std::sort(have.begin(), have.end());
      throw file_error(dir.string(), "no such folder (resolution " + res + " expected; " + town + " has: " +
                                         (have.empty() ? std::string("nothing") : join(have, ", ")) + ")");
    }
    searched.push_back(dir.string());
    for (const auto& n : files_in(dir, ".rimg")) {
      out.names.push_back(town + "/" + n);
      out.paths.push_back((dir / n).string());
    }
  }
  if (searched.empty())
    throw file_error(root.string(), std::string("no CARLA town of the ") + split_name(split) + " split (" + join(towns, ", ") + ")");
  if (out.names.empty()) throw file_error(join(searched, ", "), "no .rimg files");
  return out;  // towns in order, files sorted within: sorted by name overall
}

Listed list_at(const fs::path& root, Layout layout, Split split, int rows, int cols) {
  return layout == Layout::Carla ? list_carla(root, split, rows, cols) : list_reference(root, split);
}

// "a, b, c and 7 more"
std::string some_names(const std::vector<std::string>& v) {
  const size_t show = 10;
  std::vector<std::string> head(v.begin(), v.begin() + std::min(show, v.size()));
  std::string s = join(head, ", ");
  if (v.size() > show) s += " and " + std::to_string(v.size() - show) + " more";
  return s;
}

std::string shape_str(int rows, int cols) { return std::to_string(rows) + " x " + std::to_string(cols); }

Image read_checked(const std::string& path, int rows, int cols, const std::string& what) {
  RangeImage r = read_range_image(path);
  if (r.rows != rows || r.cols != cols)
    throw file_error(path, "shape " + shape_str(r.rows, r.cols) + ", expected " + shape_str(rows, cols) + " (" + what + ")");
  Image im(rows, cols);
  im.data = std::move(r.range);
  return im;
}

}  // namespace


DataConfig data_config(const std::string& root, const SensorProfile& profile, int factor, bool log) {
  DataConfig c;
  c.root = root;
  c.profile = profile;
  c.transform = reference_transform(profile, factor, log);
  return c;
}

std::vector<FileEntry> list_split(const DataConfig& cfg, Split split) {
  const Transform& t = cfg.transform;
  const int rows = cfg.profile.rows, cols = cfg.profile.cols;
  check_factor(rows, t.factor);
  Layout layout = cfg.layout == Layout::Auto ? detect_layout(cfg.root) : cfg.layout;
  Listed high = list_at(cfg.root, layout, split, rows, cols);

  std::vector<FileEntry> out(high.names.size());
  for (size_t i = 0; i < out.size(); ++i) out[i] = {high.names[i], high.paths[i], ""};
  if (cfg.low_root.empty()) return out;

  Layout low_layout = cfg.layout == Layout::Auto ? detect_layout(cfg.low_root) : cfg.layout;
  Listed low = list_at(cfg.low_root, low_layout, split, rows / t.factor, cols);
  // Both lists are sorted: merge, collecting the names found on one side only.
  std::vector<std::string> only_high, only_low;
  size_t a = 0, b = 0;
  while (a < high.names.size() || b < low.names.size()) {
    if (b == low.names.size() || (a < high.names.size() && high.names[a] < low.names[b])) {
      only_high.push_back(high.names[a++]);
    } else if (a == high.names.size() || low.names[b] < high.names[a]) {
      only_low.push_back(low.names[b++]);
    } else {
      out[a].low = low.paths[b];
      ++a, ++b;
    }
  }
  if (!only_high.empty() || !only_low.empty()) {
    std::string msg = std::string("the ") + split_name(split) + " files of " + cfg.root + " and " + cfg.low_root + " do not pair by name:";
    if (!only_high.empty()) msg += " only in the high-res set (" + std::to_string(only_high.size()) + "): " + some_names(only_high) + ";";
    if (!only_low.empty()) msg += " only in the low-res set (" + std::to_string(only_low.size()) + "): " + some_names(only_low) + ";";
    msg.pop_back();
    throw DataError(msg);
  }
  return out;
}

Dataset::Dataset(DataConfig cfg, Split split) : cfg_(std::move(cfg)), split_(split) {
  const Transform& t = cfg_.transform;
  if (t.crop_width < 0 || t.crop_width > cfg_.profile.cols)
    throw UsageError("crop width " + std::to_string(t.crop_width) + " must be between 0 (no crop) and the image width " +
                     std::to_string(cfg_.profile.cols));
  files_ = list_split(cfg_, split);
  Image high, low;
  load(0, high, low);
}

int Dataset::target_rows() const { return cfg_.profile.rows; }
int Dataset::input_rows() const { return cfg_.profile.rows / cfg_.transform.factor; }
int Dataset::cols() const { return cfg_.transform.crop_width > 0 ? cfg_.transform.crop_width : cfg_.profile.cols; }

void Dataset::load(size_t i, Image& high, Image& low) const {
  const FileEntry& f = files_.at(i);
  const SensorProfile& p = cfg_.profile;
  const Transform& t = cfg_.transform;
  high = read_checked(f.high, p.rows, p.cols, "high-res " + p.name);
  normalize(high, t);
  if (f.low.empty()) {
    low = keep_rows(high, t.factor);
  } else {
    low = read_checked(f.low, p.rows / t.factor, p.cols, "low-res " + p.name + ", 1/" + std::to_string(t.factor) + " of the rows");
    normalize(low, t);
  }
}

Sample Dataset::sample(size_t i, const Window& w) const {
  Image high, low;
  load(i, high, low);
  Sample s;
  s.index = i;
  s.input = apply_window(low, w);
  s.target = apply_window(high, w);
  to_network(s.input, cfg_.transform);
  to_network(s.target, cfg_.transform);
  return s;
}

Sample Dataset::train_sample(size_t i, uint64_t seed, uint64_t epoch) const {
  return sample(i, train_window(cfg_.transform, cfg_.profile.cols, seed, epoch, i));
}

Sample Dataset::eval_sample(size_t i) const { return sample(i, eval_window(cfg_.transform, cfg_.profile.cols)); }

Frame Dataset::frame(size_t i) const {
  Image high, low;
  load(i, high, low);
  Window w = eval_window(cfg_.transform, cfg_.profile.cols);
  Frame f;
  f.name = files_[i].name;
  f.path = files_[i].high;
  f.high = apply_window(high, w);
  f.low = apply_window(low, w);
  f.input = f.low;
  to_network(f.input, cfg_.transform);
  return f;
}

void Dataset::check_all() const {
  Image high, low;
  for (size_t i = 0; i < files_.size(); ++i) load(i, high, low);
}

}  // namespace tulip
