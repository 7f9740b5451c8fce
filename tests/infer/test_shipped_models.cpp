// The shipped models: found without a path, loaded by the Upsampler when no
// checkpoint is given, and better than bilinear on simulated held-out scans.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>

#include "infer/evaluate.h"
#include "infer/shipped_models.h"
#include "infer/upsampler.h"
#include "lidar/scan_io.h"
#include "sim/dataset.h"
#include "tests/infer/infer_test_util.h"
#include "util/error.h"

using namespace tulip;
namespace fs = std::filesystem;

namespace {

// Mean of one metric over a method's frames.
double mean_of(const EvalResult& r, const std::string& method, double Scores::*field) {
  const size_t m = size_t(std::find(r.methods.begin(), r.methods.end(), method) - r.methods.begin());
  double s = 0;
  for (const FrameMetrics& f : r.frames.at(m)) s += f.all.*field;
  return s / double(r.frames.at(m).size());
}

}  // namespace

TEST(ShippedModels, KittiModelIsFoundForItsProfileNames) {
  const std::string path = find_shipped_model("kitti");
  ASSERT_FALSE(path.empty());
  EXPECT_TRUE(fs::is_regular_file(path)) << path;
  EXPECT_EQ(fs::path(path).filename(), "kitti-sim.pth");
  EXPECT_EQ(find_shipped_model("hdl64"), path);
  EXPECT_EQ(resolve_checkpoint("kitti-sim"), path);
  EXPECT_EQ(resolve_checkpoint("kitti-sim.pth"), path);
  EXPECT_EQ(resolve_checkpoint("run/last.pth"), "run/last.pth");  // paths pass unchanged
}

TEST(ShippedModels, NoModelForAProfileIsAClearError) {
  EXPECT_EQ(find_shipped_model("durlar"), "");
  try {
    require_shipped_model("durlar", "--checkpoint");
    FAIL() << "no error";
  } catch (const UsageError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("durlar"), std::string::npos) << m;
    EXPECT_NE(m.find("kitti"), std::string::npos) << m;  // says what does ship
    EXPECT_NE(m.find("--checkpoint"), std::string::npos) << m;
  }
}

TEST(ShippedModels, TulipModelsFolderComesFirst) {
  tulip::testing::Scratch dir;
  fs::copy_file(find_shipped_model("kitti"), dir / "kitti-sim.pth");
  ::setenv("TULIP_MODELS", dir.path().c_str(), 1);
  const std::string found = find_shipped_model("kitti");
  const std::vector<std::string> search = model_search_path();
  ::unsetenv("TULIP_MODELS");
  EXPECT_EQ(search.front(), dir.path().string());
  EXPECT_EQ(found, dir / "kitti-sim.pth");
}

TEST(ShippedModels, UpsamplerWithoutCheckpointUsesIt) {
  UpsamplerOptions o;  // profile kitti, no checkpoint
  Upsampler up(o);
  EXPECT_EQ(up.options().checkpoint, find_shipped_model("kitti"));
  EXPECT_EQ(up.low_profile().rows, 16);
  EXPECT_EQ(up.high_profile().rows, 64);
  EXPECT_EQ(up.high_profile().cols, 1024);
  UpsamplerOptions d;
  d.profile = "durlar";
  EXPECT_THROW(Upsampler{d}, UsageError);
}

// What a user relies on when no checkpoint is given: the model is better than
// bilinear interpolation, here on simulated scans of scenes it never saw.
TEST(ShippedModels, KittiModelBeatsBilinearOnHeldOutSimulatedScans) {
  tulip::testing::Scratch dir;
  DatasetSpec spec;
  spec.out_dir = dir / "data";
  spec.profile = builtin_profile("kitti");
  spec.scene = default_scene_config(spec.profile);
  spec.val = 3;
  spec.seed = 9001;  // not the seed the shipped model was trained with
  simulate_dataset(spec);
  EvalOptions e;
  e.data = spec.out_dir;
  e.methods = {"tulip", "bilinear"};
  e.model.checkpoint = find_shipped_model("kitti");
  const EvalResult r = evaluate_split(e);
  ASSERT_EQ(r.frames.at(0).size(), 3u);
  EXPECT_LT(mean_of(r, "tulip", &Scores::mae_m), mean_of(r, "bilinear", &Scores::mae_m));
  EXPECT_LT(mean_of(r, "tulip", &Scores::chamfer_sq_m2), mean_of(r, "bilinear", &Scores::chamfer_sq_m2));
  EXPECT_GT(mean_of(r, "tulip", &Scores::iou), mean_of(r, "bilinear", &Scores::iou));
}
