// `tulip simulate` end to end through the binary (skipped when the CLI has
// not been built, e.g. a test_sim-only build).
#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "tests/support/cli.h"
#include "tests/support/scratch.h"

namespace fs = std::filesystem;

namespace {

int run(const std::string& args) { return tulip::testing::tulip_cli(args).code; }

fs::path fresh_dir(const std::string& name) {
  fs::path d = tulip::testing::fresh_path("cli_sim_" + name);
  fs::remove_all(d);
  return d;
}

}  // namespace

TEST(SimCli, SimulateWritesADataset) {
  ASSERT_TRUE(fs::exists(TULIP_BINARY)) << "build tulip_cli first: " << TULIP_BINARY;
  const fs::path out = fresh_dir("ok");
  ASSERT_EQ(run("simulate --profile kitti --out " + out.string() + " --train 2 --val 1 --seed 3 --preview 1 --quiet"), 0);
  EXPECT_TRUE(fs::exists(out / "train/00000001.npy"));
  EXPECT_TRUE(fs::exists(out / "val/00000000.npy"));
  EXPECT_TRUE(fs::exists(out / "previews/train_00000000.png"));
  EXPECT_TRUE(fs::exists(out / "dataset.json"));
  // Not empty any more: refused (usage), then replaced with --force.
  EXPECT_EQ(run("simulate --out " + out.string() + " --train 1 --quiet"), 2);
  EXPECT_EQ(run("simulate --out " + out.string() + " --train 1 --format ply --noise-free --force --quiet"), 0);
  EXPECT_TRUE(fs::exists(out / "train/00000000.ply"));
  EXPECT_FALSE(fs::exists(out / "val/00000000.npy"));
  fs::remove_all(out);
}

TEST(SimCli, BadArgumentsExitTwoAndWriteNothing) {
  ASSERT_TRUE(fs::exists(TULIP_BINARY)) << "build tulip_cli first: " << TULIP_BINARY;
  const fs::path out = fresh_dir("bad");
  EXPECT_EQ(run("simulate --out " + out.string() + " --train 1 --format xyz"), 2);
  EXPECT_EQ(run("simulate --out " + out.string() + " --train 1 --profile nosuch"), 2);
  EXPECT_EQ(run("simulate --out " + out.string() + " --train 1 --style nowhere"), 2);
  EXPECT_EQ(run("simulate --out " + out.string()), 2);  // nothing to simulate
  EXPECT_EQ(run("simulate --train 1"), 2);              // --out is required
  EXPECT_FALSE(fs::exists(out));
}

TEST(SimCli, UnwritableOutputIsADataError) {
  ASSERT_TRUE(fs::exists(TULIP_BINARY)) << "build tulip_cli first: " << TULIP_BINARY;
  const fs::path file = fresh_dir("file");
  { std::FILE* f = std::fopen(file.c_str(), "w"); std::fputs("x", f); std::fclose(f); }
  EXPECT_EQ(run("simulate --out " + file.string() + " --train 1"), 1);
  fs::remove(file);
}
