// Shared pieces of the training tests: a small simulated dataset, a tiny
// model config (scratch folders, processes, files: tests/support).
#pragma once
#include <filesystem>
#include <string>

#include "lidar/profile.h"
#include "model/config.h"
#include "sim/dataset.h"
#include "tests/support/cli.h"
#include "tests/support/files.h"
#include "tests/support/scratch.h"
#include "util/atomic_file.h"

namespace tulip::testing {

namespace fs = std::filesystem;

// Simulated kitti scans, made once per test binary.
inline std::string small_dataset(int train = 8, int val = 2) {
  static std::string root;
  if (!root.empty()) return root;
  fs::path p = remove_at_exit(fs::temp_directory_path() / ("tulip_train_data_" + std::to_string(::getpid())));
  fs::remove_all(p);
  DatasetSpec spec;
  spec.out_dir = p.string();
  spec.profile = builtin_profile("kitti");
  spec.scene = default_scene_config(spec.profile);
  spec.train = train;
  spec.val = val;
  spec.seed = 11;
  simulate_dataset(spec);
  root = p.string();
  return root;
}

// 16x128 -> 64x128 (a width crop of kitti), two stages, no randomness.
inline std::string tiny_config(const fs::path& dir, double drop_path = 0.0) {
  ModelConfig c = preset("tulip_base", {16, 128}, {64, 128});
  c.embed_dim = 8;
  c.depths = {2, 2};
  c.num_heads = {1, 2};
  c.drop_path_rate = drop_path;
  const std::string p = (dir / "tiny.json").string();
  write_atomic(p, config_to_json(c).dump(1));
  return p;
}

}  // namespace tulip::testing
