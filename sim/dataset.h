// Whole simulated datasets in the reference layout: ROOT/train/%08d.npy,
// ROOT/val/%08d.npy (H x W x 2 float32 range + intensity), ROOT/dataset.json,
// optional PNG previews; or the point clouds themselves (.bin/.pcd/.ply).
#pragma once
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "lidar/point_cloud.h"
#include "lidar/profile.h"
#include "sim/scene.h"
#include "sim/simulate.h"
#include "util/split.h"

namespace tulip {

struct DatasetSpec {
  std::string out_dir;
  SensorProfile profile;
  SceneConfig scene;        // usually default_scene_config(profile)
  SimConfig sim;            // sim.threads is ignored: scans run in parallel instead
  int train = 0, val = 0;   // number of scans per split
  uint64_t seed = 0;
  std::string format = "npy";  // npy | bin | pcd | ply
  int previews = 0;            // PNGs of the first train (then val) range images
  int threads = 0;             // 0 = hardware concurrency
  bool overwrite = false;      // replace an existing dataset in out_dir
};

// The seed of scan `index` of a split: train and val never share a scene.
uint64_t scan_seed(uint64_t base_seed, Split split, int index);

// One scan of a fresh scene: make_scene + simulate_scan with the same seed.
RangeImage simulate_sample(const RayTable& rays, const SceneConfig& scene, const SimConfig& sim, uint64_t seed);
// The same scan's laser points (simulate_points; empty without lasers).
PointCloud simulate_sample_points(const RayTable& rays, const SceneConfig& scene, const SimConfig& sim, uint64_t seed);

struct DatasetProgress {
  int done = 0, total = 0;
  double seconds = 0, scans_per_s = 0;
};
using ProgressFn = std::function<void(const DatasetProgress&)>;

// In memory: the scans of one split, as simulate_dataset would write them.
std::vector<RangeImage> simulate_split(const DatasetSpec& spec, Split split, const ProgressFn& progress = {});

// Writes the dataset: train/, val/ and previews/ each appear whole, in place
// of the old ones, once every scan is written, and dataset.json last (a run
// that fails or is killed before then leaves the old dataset). UsageError
// for a bad spec, OutputExists for an out_dir that holds a dataset without
// overwrite, DataError naming the path when a file cannot be written,
// Interrupted once a stop is requested (util/stop_signal.h).
void simulate_dataset(const DatasetSpec& spec, const ProgressFn& progress = {});

}  // namespace tulip
