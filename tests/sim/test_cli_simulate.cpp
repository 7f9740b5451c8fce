// `tulip simulate` end to end through the binary (failing with a note when
// the CLI has not been built, e.g. a test_sim-only build).
#include <gtest/gtest.h>

#include <signal.h>
#include <unistd.h>

#include <filesystem>
#include <set>
#include <string>

#include "tests/support/cli.h"
#include "tests/support/files.h"
#include "tests/support/scratch.h"
#include "util/atomic_file.h"

namespace fs = std::filesystem;

namespace {

int run(const std::string& args) { return tulip::testing::tulip_cli(args).code; }

fs::path fresh_dir(const std::string& name) {
  fs::path d = tulip::testing::fresh_path("cli_sim_" + name);
  fs::remove_all(d);
  return d;
}

// The regular files in the hidden folders of `dir`.
size_t staged_files(const fs::path& dir) {
  size_t n = 0;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().filename().string().find(".partial-") != std::string::npos)
      for (const auto& f : fs::recursive_directory_iterator(e.path())) n += f.is_regular_file();
  return n;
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
  // Holding a dataset now: refused (usage), then replaced with --force.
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

// A replacing run stopped by SIGINT, or killed outright by SIGKILL, leaves
// the old dataset as it was: SIGINT with no hidden folder, SIGKILL with one
// the next run into that folder removes.
TEST(SimCli, StoppedOrKilledWhileReplacingKeepsTheOldDataset) {
  for (const int sig : {SIGINT, SIGKILL}) {
    tulip::testing::Scratch dir;
    const fs::path out = dir.path() / "ds";
    ASSERT_EQ(run("simulate --profile kitti --out " + out.string() + " --train 2 --val 1 --seed 3 --quiet"), 0);
    const std::string scan = tulip::read_file((out / "train/00000001.npy").string());
    const std::string about = tulip::read_file((out / "dataset.json").string());
    const pid_t pid = tulip::testing::spawn_tulip({"simulate", "--profile", "kitti", "--out", out.string(), "--train",
                                                   "400", "--seed", "4", "--threads", "1", "--force", "--quiet"},
                                                  dir / "log.txt");
    for (int k = 0; k < 6000 && staged_files(out) == 0; ++k) ::usleep(10000);
    ASSERT_GT(staged_files(out), 0u) << tulip::read_file(dir / "log.txt");
    ::kill(pid, sig);
    const int code = tulip::testing::wait_exit(pid);
    EXPECT_EQ(tulip::testing::names_in(out / "train"), (std::set<std::string>{"00000000.npy", "00000001.npy"})) << sig;
    EXPECT_EQ(tulip::read_file((out / "train/00000001.npy").string()), scan) << sig;
    EXPECT_EQ(tulip::read_file((out / "dataset.json").string()), about) << sig;
    EXPECT_TRUE(fs::exists(out / "val/00000000.npy")) << sig;
    if (sig == SIGINT) {
      EXPECT_EQ(code, 130);
      EXPECT_NE(tulip::read_file(dir / "log.txt").find("stopped: " + out.string() + " is as it was"), std::string::npos)
          << tulip::read_file(dir / "log.txt");
      EXPECT_EQ(tulip::testing::names_in(out), (std::set<std::string>{"dataset.json", "train", "val"}));  // no hidden folder
      continue;
    }
    EXPECT_GT(staged_files(out), 0u);
    ASSERT_EQ(run("simulate --profile kitti --out " + out.string() + " --train 1 --val 1 --seed 5 --force --quiet"), 0);
    EXPECT_EQ(staged_files(out), 0u);
    EXPECT_EQ(tulip::testing::names_in(out), (std::set<std::string>{"dataset.json", "train", "val"}));
    EXPECT_EQ(tulip::testing::names_in(out / "train"), (std::set<std::string>{"00000000.npy"}));
  }
}

// A first run killed before any folder was in place leaves only its staging
// (and a user's other files do not count): the next run needs no --force.
TEST(SimCli, AKilledFirstRunDoesNotBlockTheNext) {
  tulip::testing::Scratch dir;
  const fs::path out = dir.path() / "ds";
  fs::create_directories(out);
  tulip::write_atomic((out / "notes.txt").string(), std::string("mine"));
  const pid_t pid = tulip::testing::spawn_tulip(
      {"simulate", "--profile", "kitti", "--out", out.string(), "--train", "400", "--threads", "1", "--quiet"},
      dir / "log.txt");
  for (int k = 0; k < 6000 && staged_files(out) == 0; ++k) ::usleep(10000);
  ASSERT_GT(staged_files(out), 0u) << tulip::read_file(dir / "log.txt");
  ::kill(pid, SIGKILL);
  tulip::testing::wait_exit(pid);
  ASSERT_EQ(run("simulate --profile kitti --out " + out.string() + " --train 1 --val 1 --quiet"), 0);
  EXPECT_EQ(tulip::testing::names_in(out), (std::set<std::string>{"dataset.json", "notes.txt", "train", "val"}));
  EXPECT_EQ(run("simulate --profile kitti --out " + out.string() + " --train 1 --quiet"), 2);  // now it holds one
}
