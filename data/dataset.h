// Reference-layout datasets: which files form a split, and how one file
// becomes a (low-res input, high-res target) pair.
//
// Layouts (docs/reference.md, Data layout):
//   reference: ROOT/train/*.npy, ROOT/val/*.npy (KITTI, DurLAR, simulated sets;
//              float32 H x W x 2 range+intensity, or H x W range)
//   carla:     ROOT/Town0N/<H>_<W>/*.rimg; Town01..Town06 train, Town07 and
//              Town10HD val (only the towns present are used)
// Files are taken in sorted name order. The input is rows 0, f, 2f, ... of the
// high-res file, or, with a low-res root, the file of the same name there (same
// layout, h x W images). Only the range channel is used.
#pragma once
#include "util/split.h"
#include <cstdint>
#include <string>
#include <vector>

#include "data/transforms.h"
#include "lidar/profile.h"

namespace tulip {

enum class Layout { Auto, Reference, Carla };  // Auto: ROOT/train or ROOT/val -> reference, Town*/ -> carla


struct DataConfig {
  std::string root;        // high-res dataset
  std::string low_root;    // "" = derive the input from the high-res files
  SensorProfile profile;   // high-res profile: files must be profile.rows x profile.cols
  Transform transform;     // see reference_transform()
  Layout layout = Layout::Auto;
};

// The usual configuration: the reference's transform for `profile` at factor f.
DataConfig data_config(const std::string& root, const SensorProfile& profile, int factor, bool log = true);

struct FileEntry {
  std::string name;  // pairing key: file name (reference), "TownNN/file" (carla)
  std::string high;  // path of the high-res file
  std::string low;   // path of the low-res file, "" = derived
};

// Files of one split, sorted by name, paired with the low-res root when set.
// DataError naming the folder: missing, empty, no towns of the split; unpaired
// names (listed) when a low-res root is given.
std::vector<FileEntry> list_split(const DataConfig& cfg, Split split);

// What evaluation needs of one frame (no augmentation; centred crop if cropping).
struct Frame {
  std::string name;
  std::string path;  // high-res file
  Image high;        // normalized (filtered) target, H x W
  Image low;         // normalized input, h x W
  Image input;       // network space of `low` (log1p when the transform logs)
};

// A network sample: both images in network space.
struct Sample {
  size_t index = 0;
  Image input;   // h x W'
  Image target;  // H x W'
};

class Dataset {
 public:
  // Lists the split and reads its first file, so a wrong root, profile or
  // shape fails here rather than deep in an epoch.
  Dataset(DataConfig cfg, Split split);

  size_t size() const { return files_.size(); }
  const std::vector<FileEntry>& files() const { return files_; }
  const DataConfig& config() const { return cfg_; }
  Split split() const { return split_; }

  int input_rows() const;
  int target_rows() const;
  int cols() const;  // after the crop

  // The sample through an explicit window (the core the others share).
  Sample sample(size_t i, const Window& w) const;
  // Training sample: random roll/crop drawn from (seed, epoch, i).
  Sample train_sample(size_t i, uint64_t seed, uint64_t epoch) const;
  // Deterministic sample (no roll, centred crop).
  Sample eval_sample(size_t i) const;
  Frame frame(size_t i) const;

  // Reads every file once (shape checks up front); DataError on the first bad one.
  void check_all() const;

 private:
  // Normalized high-res and low-res images of file i, shapes checked.
  void load(size_t i, Image& high, Image& low) const;

  DataConfig cfg_;
  Split split_;
  std::vector<FileEntry> files_;
};

}  // namespace tulip
