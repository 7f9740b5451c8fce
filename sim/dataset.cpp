#include "sim/dataset.h"

#include <atomic>
#include <chrono>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>

#include "lidar/projection.h"
#include "lidar/scan_io.h"
#include "sim/rng.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/parallel_for.h"
#include "util/png.h"
#include "util/stop_signal.h"

namespace fs = std::filesystem;

namespace tulip {
namespace {

// job(i) for i in [0, n) on `threads` workers (0: all cores), progress
// reported from the calling thread; the first exception is rethrown.
void parallel_scans(int n, int threads, const std::function<void(int)>& job, const ProgressFn& progress) {
  const auto t0 = std::chrono::steady_clock::now();
  auto report = [&](size_t done) {
    if (!progress) return;
    DatasetProgress p;
    p.done = int(done), p.total = n;
    p.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    p.scans_per_s = p.seconds > 0 ? p.done / p.seconds : 0;
    progress(p);
  };
  parallel_for_each(size_t(std::max(0, n)), threads, [&](size_t i) { job(int(i)); }, report);
}

std::string style_name(SceneStyle s) {
  static const char* names[] = {"any", "dense", "suburban", "open"};
  return names[int(s)];
}

void check_spec(const DatasetSpec& s) {
  if (s.out_dir.empty()) throw UsageError("an output folder is required");
  if (s.train < 0 || s.val < 0) throw UsageError("the train and val scan counts must be >= 0, got " + std::to_string(s.train) + " and " + std::to_string(s.val));
  if (s.train + s.val == 0) throw UsageError("nothing to simulate: the train and val scan counts are both 0");
  if (s.previews < 0) throw UsageError("the number of previews must be >= 0, got " + std::to_string(s.previews));
  if (s.format != "npy" && s.format != "bin" && s.format != "pcd" && s.format != "ply")
    throw UsageError("format '" + s.format + "' is not one of npy, bin, pcd, ply");
  if (s.sim.range_noise_m < 0 || s.sim.range_noise_per_m < 0 || s.sim.dropout_random < 0 || s.sim.dropout_random > 1 || s.sim.dropout_grazing < 0 ||
      s.sim.dropout_grazing > 1)
    throw UsageError("simulation: noise and dropout parameters must be >= 0 (dropouts <= 1)");
}

nlohmann::json describe(const DatasetSpec& s) {
  const SensorProfile& p = s.profile;
  const SimConfig& c = s.sim;
  nlohmann::json j;
  j["generator"] = std::string("tulip simulate ") + TULIP_VERSION;
  j["profile"] = {{"name", p.name}, {"rows", p.rows}, {"cols", p.cols}, {"max_range", p.max_range},
                  {"min_range", p.min_range}};
  j["layout"] = {{"train", "train/%08d." + s.format}, {"val", "val/%08d." + s.format},
                 {"content", s.format == "npy" ? "H x W x 2 float32: range (m, 0 = no return), intensity"
                                               : "points in the sensor frame: x y z intensity"}};
  j["train"] = s.train;
  j["val"] = s.val;
  j["seed"] = s.seed;
  j["scene_seeds"] = "train i: mix(seed) + 2i, val i: mix(seed) + 2i + 1 (disjoint)";
  j["sim"] = {{"max_range", c.max_range > 0 ? c.max_range : p.max_range},
              {"min_range", c.min_range},
              {"range_noise_m", c.range_noise_m},
              {"range_noise_per_m", c.range_noise_per_m},
              {"dropout_random", c.dropout_random},
              {"dropout_grazing", c.dropout_grazing},
              {"grazing_cos", c.grazing_cos},
              {"weak_return", c.weak_return},
              {"material_dropout", c.material_dropout},
              {"surface_relief", c.surface_relief},
              {"edge_mixing", c.edge_mixing},
              {"intensity_noise", c.intensity_noise},
              {"pitch_roll_jitter_deg", c.pitch_roll_jitter_deg},
              {"laser_beams", c.laser_beams && !laser_sensor(p).empty()},
              {"noise_free", c.range_noise_m == 0 && c.range_noise_per_m == 0 && c.dropout_random == 0 && c.dropout_grazing == 0 &&
                                 c.weak_return == 0 && !c.material_dropout && !c.surface_relief && c.intensity_noise == 0}};
  j["scene"] = {{"style", style_name(s.scene.style)}, {"sensor_height", s.scene.sensor_height},
                {"extent", s.scene.extent},           {"slope_max", s.scene.slope_max},
                {"roughness", s.scene.roughness},     {"density", s.scene.density}};
  return j;
}

// out_dir itself: made when missing; one that holds a dataset (what the run
// replaces: train/, val/, previews/, dataset.json) only with overwrite.
// Other files, and the staging a killed run left, do not count.
void check_out_dir(const DatasetSpec& s) {
  const fs::path root(s.out_dir);
  std::error_code ec;
  if (fs::exists(root, ec) && !fs::is_directory(root, ec)) throw file_error(s.out_dir, "exists and is not a folder");
  for (const char* part : {"train", "val", "previews", "dataset.json"})
    if (fs::exists(root / part, ec) && !s.overwrite)
      throw OutputExists(s.out_dir + ": holds a dataset (" + part + "; replacing it was not allowed)");
  fs::create_directories(root, ec);
  if (ec) throw file_error(s.out_dir, "cannot create folder: " + ec.message());
}

// The dataset's folders (train, val, previews when asked for), each written
// into a hidden folder and put in place of the old one only once every scan
// is written: a run that fails or is killed leaves the old dataset.
class StagedDataset {
 public:
  explicit StagedDataset(const DatasetSpec& s) : root_(s.out_dir), previews_(s.previews > 0) {
    for (const char* name : {"train", "val", "previews"})
      if (previews_ || std::string(name) != "previews")
        folders_.emplace(name, std::make_unique<StagedFolder>(root_ / name, StagedFolder::Reveal::AtPublishReplacing));
  }
  std::string file(const std::string& folder, const std::string& name) const { return folders_.at(folder)->file(name); }
  // The old dataset.json goes first (a dataset without one is not
  // complete), then each folder replaces the old one, then the new
  // description is written.
  void publish(const std::string& description) {
    std::error_code ec;
    fs::remove(root_ / "dataset.json", ec);
    for (auto& [name, folder] : folders_) folder->publish();
    if (!previews_) fs::remove_all(root_ / "previews", ec);
    write_atomic((root_ / "dataset.json").string(), description);
  }

 private:
  fs::path root_;
  bool previews_;
  std::map<std::string, std::unique_ptr<StagedFolder>> folders_;
};

}  // namespace

uint64_t scan_seed(uint64_t base, Split split, int index) {
  return mix64(base) + 2 * uint64_t(index) + (split == Split::Val ? 1 : 0);
}

RangeImage simulate_sample(const RayTable& rays, const SceneConfig& scene, const SimConfig& sim, uint64_t seed) {
  SimConfig one = sim;
  one.threads = 1;
  return simulate_scan(make_scene(seed, scene), rays, one, seed);
}

PointCloud simulate_sample_points(const RayTable& rays, const SceneConfig& scene, const SimConfig& sim, uint64_t seed) {
  SimConfig one = sim;
  one.threads = 1;
  return simulate_points(make_scene(seed, scene), rays, one, seed);
}

std::vector<RangeImage> simulate_split(const DatasetSpec& spec, Split split, const ProgressFn& progress) {
  const int n = split == Split::Train ? spec.train : spec.val;
  if (n < 0) throw UsageError("scan count must be >= 0");
  std::vector<RangeImage> out(size_t(std::max(n, 0)));
  if (n == 0) return out;
  const RayTable rays = make_ray_table(spec.profile);
  parallel_scans(
      n, spec.threads,
      [&](int i) { out[size_t(i)] = simulate_sample(rays, spec.scene, spec.sim, scan_seed(spec.seed, split, i)); },
      progress);
  return out;
}

void simulate_dataset(const DatasetSpec& spec, const ProgressFn& progress) {
  check_spec(spec);
  check_out_dir(spec);
  StagedDataset staged(spec);
  const RayTable rays = make_ray_table(spec.profile);
  const int total = spec.train + spec.val;
  const bool row0_bottom = spec.profile.rows_ascend();
  WriteOptions deferred;
  deferred.durability = Durability::Deferred;  // synced together when published
  parallel_scans(
      total, spec.threads,
      [&](int k) {
        if (stop_requested()) throw Interrupted(spec.out_dir + " is as it was (a dataset appears only once complete)");
        const Split split = k < spec.train ? Split::Train : Split::Val;
        const int i = split == Split::Train ? k : k - spec.train;
        const uint64_t seed = scan_seed(spec.seed, split, i);
        char name[32];
        std::snprintf(name, sizeof name, "%08d.", i);
        const std::string file = staged.file(split_name(split), name + spec.format);
        RangeImage img;
        if (spec.format != "npy" && uses_lasers(rays, spec.sim)) {  // the lasers' own points, as the sensor's files
          const PointCloud cloud = simulate_sample_points(rays, spec.scene, spec.sim, seed);
          write_scan(file, cloud, deferred);
          img = project(cloud, spec.profile);
        } else {
          img = simulate_sample(rays, spec.scene, spec.sim, seed);
          if (spec.format == "npy") write_range_image(file, img, Durability::Deferred);
          else write_scan(file, scan_points(img, spec.profile), deferred);
        }
        if (k < spec.previews) {
          std::snprintf(name, sizeof name, "_%08d.png", i);
          write_range_png(staged.file("previews", split_name(split) + std::string(name)), img.range, img.rows,
                          img.cols, spec.profile.max_range, row0_bottom, Durability::Deferred);
        }
      },
      progress);
  staged.publish(describe(spec).dump(2) + "\n");
}

}  // namespace tulip
