#include "lidar/prepare.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <random>
#include <set>
#include <sstream>
#include <thread>

#include "lidar/projection.h"
#include "lidar/scan_io.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/parallel_for.h"
#include "util/stop_signal.h"

namespace fs = std::filesystem;

namespace tulip {

namespace {

struct Drive {
  std::string name;                 // folder name, e.g. 2011_09_26_drive_0001_sync
  std::vector<std::string> frames;  // sorted .bin paths
};

std::vector<std::string> bin_files(const fs::path& dir) {
  std::vector<std::string> v;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec))
    if (e.is_regular_file() && e.path().extension() == ".bin") v.push_back(e.path().string());
  std::sort(v.begin(), v.end());
  return v;
}

std::vector<fs::path> sorted_subdirs(const fs::path& dir) {
  std::vector<fs::path> v;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec))
    if (e.is_directory()) v.push_back(e.path());
  std::sort(v.begin(), v.end());
  return v;
}

void require_dir(const std::string& raw) {
  std::error_code ec;
  if (!fs::is_directory(raw, ec)) throw file_error(raw, "raw data folder does not exist or is not a folder");
}

std::vector<Drive> find_kitti_drives(const std::string& raw) {
  require_dir(raw);
  std::vector<Drive> drives;
  auto try_drive = [&](const fs::path& d) {
    const fs::path data = d / "velodyne_points" / "data";
    std::error_code ec;
    if (!fs::is_directory(data, ec)) return false;
    Drive dr{d.filename().string(), bin_files(data)};
    if (!dr.frames.empty()) drives.push_back(dr);
    return true;
  };
  for (const fs::path& d : sorted_subdirs(raw))
    if (!try_drive(d))
      for (const fs::path& dd : sorted_subdirs(d)) try_drive(dd);  // <date>/<drive>
  std::sort(drives.begin(), drives.end(), [](const Drive& a, const Drive& b) { return a.name < b.name; });
  for (size_t i = 1; i < drives.size(); ++i)
    if (drives[i].name == drives[i - 1].name) throw file_error(raw, "drive name " + drives[i].name + " appears twice");
  if (drives.empty()) throw file_error(raw, "no KITTI drives found (<drive>/velodyne_points/data/*.bin)");
  return drives;
}

std::vector<std::string> read_list(const std::string& path) {
  std::istringstream ss(read_file(path));
  std::vector<std::string> names;
  for (std::string line; std::getline(ss, line);) {
    const auto a = line.find_first_not_of(" \t\r"), b = line.find_last_not_of(" \t\r");
    if (a == std::string::npos || line[a] == '#') continue;
    std::string n = line.substr(a, b - a + 1);
    while (n.size() > 1 && n.back() == '/') n.pop_back();
    names.push_back(fs::path(n).filename().string());  // "2011_09_26/2011_09_26_drive_0001_sync" works too
  }
  if (names.empty()) throw file_error(path, "drive list is empty");
  return names;
}

uint64_t fnv1a(const std::string& s) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
  return h;
}

// Fisher-Yates with mt19937_64's raw output: the same on every platform
// (std::shuffle's distribution is implementation-defined).
template <class T>
void portable_shuffle(std::vector<T>& v, uint64_t seed) {
  std::mt19937_64 rng(seed);
  for (size_t i = v.size(); i > 1; --i) std::swap(v[i - 1], v[rng() % i]);
}

// The frames of `drives` for one split of `total` frames.
std::vector<std::string> sample_split(const std::vector<Drive>& drives, size_t total, uint64_t seed) {
  std::vector<size_t> sizes;
  for (const Drive& d : drives) sizes.push_back(d.frames.size());
  const std::vector<size_t> quota = split_quota(sizes, total, seed);
  std::vector<std::string> out;
  for (size_t d = 0; d < drives.size(); ++d)
    for (size_t i : sample_indices(sizes[d], quota[d], seed ^ fnv1a(drives[d].name))) out.push_back(drives[d].frames[i]);
  return out;
}

}  // namespace

std::vector<size_t> sample_indices(size_t n, size_t k, uint64_t seed) {
  std::vector<size_t> idx(n);
  for (size_t i = 0; i < n; ++i) idx[i] = i;
  if (k >= n) return idx;
  portable_shuffle(idx, seed);
  idx.resize(k);
  std::sort(idx.begin(), idx.end());
  return idx;
}

std::vector<size_t> split_quota(const std::vector<size_t>& sizes, size_t total, uint64_t seed) {
  size_t sum = 0, nonempty = 0;
  for (size_t s : sizes) sum += s, nonempty += s > 0;
  if (total >= sum) return sizes;
  std::vector<size_t> q(sizes.size(), 0);
  if (total < nonempty) {  // fewer frames than drives: one frame from each of `total` seeded drives
    std::vector<size_t> ids;
    for (size_t d = 0; d < sizes.size(); ++d)
      if (sizes[d]) ids.push_back(d);
    portable_shuffle(ids, seed);
    for (size_t i = 0; i < total; ++i) q[ids[i]] = 1;
    return q;
  }
  // One frame per drive, the rest in proportion to what each drive has left
  // (largest remainders first, ties by drive order).
  const size_t rest = total - nonempty, pool = sum - nonempty;
  std::vector<std::pair<double, size_t>> frac;
  size_t given = 0;
  for (size_t d = 0; d < sizes.size(); ++d) {
    if (!sizes[d]) continue;
    const double share = pool ? double(rest) * double(sizes[d] - 1) / double(pool) : 0.0;
    q[d] = 1 + size_t(share);
    given += q[d];
    frac.push_back({share - double(size_t(share)), d});
  }
  std::stable_sort(frac.begin(), frac.end(), [](auto& a, auto& b) { return a.first > b.first; });
  for (size_t i = 0; given < total && i < frac.size(); ++i)
    if (q[frac[i].second] < sizes[frac[i].second]) ++q[frac[i].second], ++given;
  return q;
}

PreparePlan plan_kitti(const std::string& raw, const KittiPrepareOptions& opt) {
  const std::vector<Drive> drives = find_kitti_drives(raw);
  std::vector<Drive> train, val;
  if (!opt.train_list.empty() || !opt.val_list.empty()) {
    if (opt.train_list.empty() || opt.val_list.empty())
      throw UsageError("the train and val drive lists go together: give both or neither");
    auto pick = [&](const std::string& list, std::vector<Drive>& into) {
      for (const std::string& n : read_list(list)) {
        auto it = std::find_if(drives.begin(), drives.end(), [&](const Drive& d) { return d.name == n; });
        if (it == drives.end()) throw file_error(list, "drive " + n + " is not under " + raw);
        into.push_back(*it);
      }
    };
    pick(opt.train_list, train);
    pick(opt.val_list, val);
    for (const Drive& t : train)
      for (const Drive& v : val)
        if (t.name == v.name) throw file_error(opt.val_list, "drive " + v.name + " is also in " + opt.train_list);
  } else {
    if (drives.size() < 2)
      throw UsageError(raw + ": one drive cannot be split into train and val; give train and val drive lists");
    std::vector<size_t> order(drives.size());
    for (size_t i = 0; i < order.size(); ++i) order[i] = i;
    portable_shuffle(order, opt.seed);
    const double share = double(opt.num_val) / double(std::max<size_t>(1, opt.num_train + opt.num_val));
    const size_t nval = std::clamp<size_t>(size_t(double(drives.size()) * share + 0.5), 1, drives.size() - 1);
    std::vector<size_t> vi(order.begin(), order.begin() + nval), ti(order.begin() + nval, order.end());
    std::sort(vi.begin(), vi.end());
    std::sort(ti.begin(), ti.end());
    for (size_t i : ti) train.push_back(drives[i]);
    for (size_t i : vi) val.push_back(drives[i]);
  }
  std::sort(train.begin(), train.end(), [](const Drive& a, const Drive& b) { return a.name < b.name; });
  std::sort(val.begin(), val.end(), [](const Drive& a, const Drive& b) { return a.name < b.name; });
  PreparePlan plan;
  plan.train = sample_split(train, opt.num_train, opt.seed);
  plan.val = sample_split(val, opt.num_val, opt.seed + 1);
  return plan;
}

PreparePlan plan_durlar(const std::string& raw, const std::function<void(const std::string&)>& warn) {
  require_dir(raw);
  PreparePlan plan;
  auto add = [&](const std::string& date, size_t every, std::vector<std::string>& into) {
    const fs::path data = fs::path(raw) / ("DurLAR_" + date) / "ouster_points" / "data";
    std::error_code ec;
    if (!fs::is_directory(data, ec)) {
      if (warn) warn("drive DurLAR_" + date + " not found under " + raw + " (skipped)");
      return;
    }
    const std::vector<std::string> frames = bin_files(data);
    for (size_t i = 0; i < frames.size(); i += every) into.push_back(frames[i]);
  };
  for (const char* d : {"20210716", "20211012", "20211208", "20210901"}) add(d, 4, plan.train);
  add("20211209", 10, plan.val);
  if (plan.train.empty()) throw file_error(raw, "no DurLAR train frames (DurLAR_<date>/ouster_points/data/*.bin)");
  if (plan.val.empty()) throw file_error(raw, "no DurLAR test frames (DurLAR_20211209/ouster_points/data/*.bin)");
  return plan;
}

namespace {

// Splits written into hidden folders beside them and moved into place (in
// place of an old one) by publish(name): a failure, or a split never
// published, leaves nothing.
class StagedSplits {
 public:
  StagedSplits(const std::string& out, const std::vector<std::string>& names, bool force) {
    for (const std::string& name : names) {
      const fs::path dir = fs::path(out) / name;
      std::error_code ec;
      if (fs::exists(dir, ec) && !fs::is_empty(dir, ec) && !force)
        throw OutputExists(dir.string() + ": already exists and is not empty (replacing it was not allowed)");
    }
    for (const std::string& name : names)
      splits_.emplace(name, std::make_unique<StagedFolder>(fs::path(out) / name, StagedFolder::Reveal::AtPublishReplacing));
  }

  // Where frame `index` of split `name` is written (Durability::Deferred).
  std::string file(const std::string& name, size_t index) const {
    char base[32];
    std::snprintf(base, sizeof base, "%08zu.npy", index);
    return split(name).file(base);
  }
  void publish(const std::string& name) { split(name).publish(); }

 private:
  StagedFolder& split(const std::string& name) const {
    const auto it = splits_.find(name);
    if (it == splits_.end()) throw UsageError("no split " + name);
    return *it->second;
  }
  std::map<std::string, std::unique_ptr<StagedFolder>> splits_;
};

Interrupted prepare_stopped(const std::string& out) {
  return Interrupted(out + " is as it was (its splits are replaced only once complete)");
}

void check_val_every(int val_every) {
  if (val_every < 0) throw UsageError("the val split's spacing must be >= 0, got " + std::to_string(val_every));
}

bool is_val_frame(size_t index, int val_every) { return val_every > 0 && (index + 1) % size_t(val_every) == 0; }

RangeImage project_source(const PointCloud& cloud, const SensorProfile& profile, const std::string& source) {
  try {
    return project(cloud, profile);
  } catch (const DataError& e) {
    throw file_error(source, e.what());
  }
}

}  // namespace

PreparePlan plan_scans(const std::string& dir, int val_every, const ReadOptions& read) {
  require_dir(dir);
  check_val_every(val_every);
  std::vector<std::string> files;
  std::error_code ec;
  for (auto it = fs::recursive_directory_iterator(dir, ec); !ec && it != fs::recursive_directory_iterator();
       it.increment(ec)) {
    if (!it->is_regular_file()) continue;
    const std::string path = it->path().string();
    const ScanFormat f = format_from_extension(path);
    if (f == ScanFormat::Bin || f == ScanFormat::Pcd || f == ScanFormat::Ply) files.push_back(path);
    if (f == ScanFormat::Npy) {
      if (is_range_image_file(path))
        throw file_error(path, "is a range image, not a scan: a folder of range images is already a dataset split");
      files.push_back(path);
    }
  }
  if (ec) throw file_error(dir, "cannot list: " + ec.message());
  std::sort(files.begin(), files.end());
  if (files.empty()) throw file_error(dir, "no scans (.bin, .pcd, .ply, .npy points) in this folder or below");
  PreparePlan plan;
  plan.read = read;
  for (size_t i = 0; i < files.size(); ++i) (is_val_frame(i, val_every) ? plan.val : plan.train).push_back(files[i]);
  if (plan.train.empty())
    throw UsageError(dir + ": " + std::to_string(files.size()) + " scans leave none for training with every " +
                     std::to_string(val_every) + " in val");
  return plan;
}

PrepareResult build_dataset(const PreparePlan& plan, const SensorProfile& profile, const std::string& out, int threads,
                            bool force, const std::function<void(size_t, size_t)>& progress) {
  std::vector<std::string> names;
  if (!plan.train.empty()) names.push_back("train");
  if (!plan.val.empty()) names.push_back("val");
  StagedSplits staged(out, names, force);
  struct Job {
    const std::string* src;
    std::string dst;
  };
  std::vector<Job> jobs;
  for (auto [name, src] : {std::pair{"train", &plan.train}, std::pair{"val", &plan.val}})
    for (size_t i = 0; i < src->size(); ++i) jobs.push_back({&(*src)[i], staged.file(name, i)});

  const auto t0 = std::chrono::steady_clock::now();
  std::mutex mu;
  size_t done = 0;
  parallel_for_each(jobs.size(), std::max(1, threads), [&](size_t j) {
    if (stop_requested()) throw prepare_stopped(out);
    write_range_image(jobs[j].dst, project_source(read_scan(*jobs[j].src, plan.read), profile, *jobs[j].src),
                      Durability::Deferred);
    std::lock_guard<std::mutex> lock(mu);
    ++done;
    if (progress) progress(done, jobs.size());
  });
  for (const std::string& name : names) staged.publish(name);
  PrepareResult r;
  r.frames = jobs.size();
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return r;
}

PrepareResult build_dataset_from_capture(const std::string& pcap, const CaptureOptions& capture,
                                         const SensorProfile& profile, const std::string& out, int val_every,
                                         bool force, const std::function<void(size_t, size_t)>& progress) {
  check_val_every(val_every);
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<std::string> names = {"train"};
  if (val_every > 0) names.push_back("val");
  StagedSplits staged(out, names, force);
  size_t frames = 0, train = 0, val = 0;
  read_capture(pcap, capture, [&](CaptureFrame& f) {
    if (stop_requested()) throw prepare_stopped(out);
    const std::string source = pcap + " (frame " + std::to_string(f.frame_id) + ")";
    const bool to_val = is_val_frame(frames++, val_every);
    const std::string dst = to_val ? staged.file("val", val++) : staged.file("train", train++);
    write_range_image(dst, project_source(f.cloud, profile, source), Durability::Deferred);
    if (progress) progress(frames, 0);
    return true;
  });
  if (train == 0)
    throw file_error(pcap, std::to_string(frames) + " complete frames leave none for training" +
                               (val_every > 0 ? " with every " + std::to_string(val_every) + " in val" : ""));
  staged.publish("train");
  if (val > 0) staged.publish("val");  // too few frames for one: no val split
  PrepareResult r;
  r.frames = frames;
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return r;
}

}  // namespace tulip
