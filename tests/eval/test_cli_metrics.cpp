// `tulip metrics` end to end through the built binary.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "lidar/npy.h"
#include "tests/support/cli.h"
#include "util/atomic_file.h"
#include "tests/support/scratch.h"

namespace fs = std::filesystem;
using namespace tulip;

namespace {
const std::string kDir = std::string(TULIP_FIXTURES) + "/metrics/simulated_bilinear/";

struct CliResult {
  int rc;
  std::string out, err;
};

class CliMetrics : public ::testing::Test {
 protected:
  fs::path tmp;
  void SetUp() override {
    ASSERT_TRUE(fs::exists(TULIP_BINARY)) << "build tulip_cli first: " << TULIP_BINARY;
    tmp = tulip::testing::fresh_path("cli_metrics");
    fs::create_directories(tmp);
  }
  void TearDown() override { fs::remove_all(tmp); }
  CliResult run(const std::string& args) {
    const auto r = tulip::testing::tulip_cli_streams("metrics " + args, (tmp / "stderr").string());
    return {r.code, r.out, r.err};
  }
  std::string image(const std::string& name, int rows, int cols, float value) {
    const std::string path = (tmp / name).string();
    std::vector<float> v(size_t(rows) * cols, value);
    write_npy(path, v.data(), {size_t(rows), size_t(cols)});
    return path;
  }
};
}  // namespace

TEST_F(CliMetrics, FixtureFrameMatchesExpected) {
  const std::string json = (tmp / "m.json").string();
  const CliResult r = run("--gt " + kDir + "gt_64x1024.npy --pred " + kDir + "pred_64x1024.npy --profile kitti --json " + json);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("chamfer_sq_m2"), std::string::npos);
  nlohmann::json got, want;
  std::ifstream(json) >> got;
  std::ifstream(kDir + "expected.json") >> want;
  EXPECT_EQ(got["protocol"], "official");
  for (const auto& [name, v] : want["metrics"].items())
    EXPECT_NEAR(got["metrics"]["all"][name].get<double>(), v.get<double>(), 1e-4 * std::fabs(v.get<double>())) << name;
  EXPECT_TRUE(got["metrics"]["bins"].contains("0-30m"));
}

TEST_F(CliMetrics, ValidProtocolRuns) {
  const CliResult r = run("--gt " + kDir + "gt_64x1024.npy --pred " + kDir + "pred_64x1024.npy --profile kitti --protocol valid");
  EXPECT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("protocol valid"), std::string::npos);
}

TEST_F(CliMetrics, MismatchedShapesFailNamingTheFile) {
  const std::string pred = image("pred32.npy", 32, 1024, 0.1f), json = (tmp / "m.json").string();
  const CliResult r = run("--gt " + kDir + "gt_64x1024.npy --pred " + pred + " --profile kitti --json " + json);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find(pred), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(json));
}

TEST_F(CliMetrics, ShapeNotFittingProfileFails) {
  const std::string gt = image("gt.npy", 60, 1024, 0.1f), pred = image("pred.npy", 60, 1024, 0.1f);
  const CliResult r = run("--gt " + gt + " --pred " + pred + " --profile kitti");
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("profile 'kitti'"), std::string::npos) << r.err;
  const std::string low = image("low.npy", 16, 1024, 0.1f);  // kitti's low-res size is no ground truth
  const CliResult l = run("--gt " + low + " --pred " + low + " --profile kitti");
  EXPECT_EQ(l.rc, 1);
  EXPECT_NE(l.err.find("low-res"), std::string::npos) << l.err;
}

TEST_F(CliMetrics, NaNInputFailsWithPosition) {
  const std::string gt = (tmp / "gt.npy").string();
  std::vector<float> v(64 * 1024, 0.2f);
  v[3 * 1024 + 9] = NAN;
  write_npy(gt, v.data(), {64, 1024});
  const CliResult r = run("--gt " + gt + " --pred " + kDir + "pred_64x1024.npy --profile kitti");
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find(gt), std::string::npos);
  EXPECT_NE(r.err.find("row 3, column 9"), std::string::npos) << r.err;
}

TEST_F(CliMetrics, UsageErrorsExitTwo) {
  const std::string gt = kDir + "gt_64x1024.npy", pred = kDir + "pred_64x1024.npy";
  EXPECT_EQ(run("--gt " + gt + " --pred " + pred + " --profile kitti --protocol strict").rc, 2);
  EXPECT_EQ(run("--gt " + gt + " --pred " + pred + " --profile kitti --factor 5").rc, 2);
  EXPECT_EQ(run("--gt " + gt + " --pred " + pred + " --profile kitti --downsample 5").rc, 2);  // the older spelling
  EXPECT_EQ(run("--gt " + gt + " --pred " + pred + " --profile nosuch").rc, 2);
  EXPECT_EQ(run("--gt " + gt + " --profile kitti").rc, 2);  // --pred missing
  EXPECT_EQ(run("--gt " + (tmp / "absent.npy").string() + " --pred " + pred + " --profile kitti").rc, 1);
}

// --mc is a pass count, as in upsample and eval.
TEST_F(CliMetrics, McIsAPassCount) {
  const std::string gt = kDir + "gt_64x1024.npy", pred = kDir + "pred_64x1024.npy", json = (tmp / "mc.json").string();
  const CliResult r = run("--gt " + gt + " --pred " + pred + " --profile kitti --mc 50 --json " + json);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find(", mc"), std::string::npos) << r.out;
  nlohmann::json got;
  std::ifstream(json) >> got;
  EXPECT_EQ(got["mc_passes"], 50);
  EXPECT_EQ(run("--gt " + gt + " --pred " + pred + " --profile kitti --mc -1").rc, 2);
  EXPECT_EQ(run("--gt " + gt + " --pred " + pred + " --profile kitti --mc").rc, 2);  // a count, not a flag
}
