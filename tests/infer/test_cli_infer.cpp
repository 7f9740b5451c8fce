// End to end through the binary: simulate a tiny kitti set, train a tiny
// model briefly, `tulip upsample` scans and folders, `tulip eval` the split.
#include <gtest/gtest.h>

#include "tests/support/cli.h"
#include <signal.h>
#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <set>
#include <thread>
#include <nlohmann/json.hpp>

#include "lidar/npy.h"
#include "lidar/scan_io.h"
#include "model/config.h"
#include "tests/infer/infer_test_util.h"
#include "tests/support/files.h"
#include "util/atomic_file.h"
#include "util/progress.h"

using tulip::testing::CliRun;
using tulip::testing::tulip_cli;

using namespace tulip;
namespace fs = std::filesystem;

namespace cli_infer_test {  // named: a fixture type in an anonymous namespace warns in a unity build


bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

// One dataset and one trained checkpoint for the whole suite. A failure while
// making them fails every test (gtest would otherwise report them skipped).
class EndToEnd : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { setup_error_ = prepare(); }
  void SetUp() override { ASSERT_TRUE(setup_error_.empty()) << setup_error_; }
  static void TearDownTestSuite() { fs::remove_all(root_); }

  // "" when the dataset, the scans and the checkpoint are ready, else what failed.
  static std::string prepare() {
    root_ = tulip::testing::fresh_path("infer_e2e");
    fs::remove_all(root_);
    fs::create_directories(root_);
    data_ = (root_ / "sim").string();
    CliRun r = tulip_cli("simulate --profile kitti --out " + data_ + " --train 2 --val 2 --seed 3 --quiet");
    if (r.code != 0) return "simulate: " + r.out;
    r = tulip_cli("simulate --profile kitti --out " + (root_ / "bin").string() +
                  " --val 2 --format bin --seed 4 --quiet");
    if (r.code != 0) return "simulate --format bin: " + r.out;
    for (const auto& e : fs::recursive_directory_iterator(root_ / "bin"))
      if (e.path().extension() == ".bin") bins_.push_back(e.path().string());
    std::sort(bins_.begin(), bins_.end());
    if (bins_.size() != 2u) return "expected 2 .bin scans, found " + std::to_string(bins_.size());
    const std::string cfg = (root_ / "tiny.json").string();
    write_atomic(cfg, config_to_json(tulip::testing::tiny_config()).dump());
    r = tulip_cli("train --data " + data_ + " --profile kitti --config " + cfg + " --out " + (root_ / "run").string() +
                  " --epochs 1 --batch 2 --warmup-epochs 0 --lr 0.001 --eval-every 0 --workers 1 --quiet");
    if (r.code != 0) return "train: " + r.out;
    ck_ = (root_ / "run" / "last.pth").string();
    if (!fs::exists(ck_)) return "train wrote no " + ck_ + ": " + r.out;
    return "";
  }

  static fs::path root_;
  static std::string data_, ck_, setup_error_;
  static std::vector<std::string> bins_;
};
fs::path EndToEnd::root_;
std::string EndToEnd::data_, EndToEnd::ck_, EndToEnd::setup_error_;
std::vector<std::string> EndToEnd::bins_;

}  // namespace cli_infer_test
using namespace cli_infer_test;

TEST_F(EndToEnd, UpsampleBinScanToPly) {
  tulip::testing::Scratch out;
  const CliRun r = tulip_cli("upsample --checkpoint " + ck_ + " --input " + bins_[0] + " --output " +
                             (out / "dense.ply") + " --range-image");
  ASSERT_EQ(r.code, 0) << r.out;
  const PointCloud dense = read_scan(out / "dense.ply");
  const PointCloud sparse = read_scan(bins_[0]);
  EXPECT_GT(dense.size(), 0u);
  EXPECT_TRUE(contains(r.out, std::to_string(dense.size()) + " points")) << r.out;
  // The predicted range image: its measured rows hold the scan's low-res projection's returns.
  const NpyArray img = read_npy(out / "dense_range.npy");
  EXPECT_EQ(img.shape, (std::vector<size_t>{64, 1024, 2}));
  size_t returned = 0;
  for (size_t i = 0; i < 64 * 1024; ++i) returned += img.data[2 * i] > 0.f;
  EXPECT_EQ(returned, dense.size());
  EXPECT_TRUE(fs::exists(out / "dense_range.png"));
  EXPECT_FALSE(fs::exists(out / "dense_sigma.npy"));
  (void)sparse;
}

TEST_F(EndToEnd, UpsampleWithMcWritesSigma) {
  tulip::testing::Scratch out;
  const CliRun r = tulip_cli("upsample --checkpoint " + ck_ + " --input " + bins_[1] + " --output " +
                             (out / "dense") + " --format pcd --mc 8 --mc-batch 4 --sigma");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_GT(read_scan(out / "dense.pcd").size(), 0u);
  const NpyArray s = read_npy(out / "dense_sigma.npy");
  EXPECT_EQ(s.shape, (std::vector<size_t>{64, 1024}));
  float mx = 0;
  for (float v : s.data) mx = std::max(mx, v);
  EXPECT_GT(mx, 0.f);  // drop path samples even though dropout rates are 0
  EXPECT_TRUE(contains(r.out, "uncertain pixels dropped")) << r.out;
  // The same seed gives the same sigma; another seed other samples.
  const std::string again = "upsample --checkpoint " + ck_ + " --input " + bins_[1] + " --output " + (out / "again") +
                            " --format pcd --mc 8 --mc-batch 4 --sigma";
  ASSERT_EQ(tulip_cli(again).code, 0);
  EXPECT_EQ(read_npy(out / "again_sigma.npy").data, s.data);
  ASSERT_EQ(tulip_cli(again + " --seed 7").code, 0);
  EXPECT_NE(read_npy(out / "again_sigma.npy").data, s.data);
  // --sigma needs --mc.
  EXPECT_EQ(tulip_cli("upsample --checkpoint " + ck_ + " --input " + bins_[1] + " --output " + (out / "x.ply") +
                      " --sigma").code, 2);
}

TEST_F(EndToEnd, UpsampleFolderReportsBadFilesAndGoesOn) {
  tulip::testing::Scratch in, out;
  fs::copy_file(bins_[0], in / "a.bin");
  fs::copy_file(fs::path(data_) / "val" / "00000000.npy", in / "b.npy");  // a full-res range image
  write_atomic(in / "c.bin", std::string("12345"));                         // not a multiple of 16 bytes
  write_atomic(in / "notes.txt", std::string("ignored"));
  const CliRun r = tulip_cli("upsample --checkpoint " + ck_ + " --input " + in.path().string() + " --output " +
                             (out / "dense") + " --batch 2 --range-image");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_TRUE(contains(r.out, in / "c.bin")) << r.out;
  EXPECT_TRUE(contains(r.out, "1 of 3 files failed")) << r.out;
  EXPECT_GT(read_scan(out / "dense/a.ply").size(), 0u);
  EXPECT_GT(read_scan(out / "dense/b.ply").size(), 0u);
  // Each result's files and nothing else: no temporaries, no hidden folder.
  std::set<std::string> names;
  for (const auto& e : fs::directory_iterator(out / "dense")) names.insert(e.path().filename().string());
  EXPECT_EQ(names, (std::set<std::string>{"a.ply", "a_range.npy", "a_range.png", "b.ply", "b_range.npy", "b_range.png"}));
}

namespace {

// .ply results in `dense` so far.
size_t results_in(const fs::path& dense) {
  std::error_code ec;
  size_t n = 0;
  for (auto it = fs::directory_iterator(dense, ec); !ec && it != fs::directory_iterator(); it.increment(ec))
    n += it->path().extension() == ".ply";
  return n;
}

// `tulip upsample` of 1000 names for one scan (hard links: seconds of work
// with the shipped model) into `dense`, returned once the first results appear.
pid_t long_upsample(const std::string& scan, const tulip::testing::Scratch& in, const fs::path& dense,
                    const std::string& log) {
  for (int i = 0; i < 1000; ++i) {
    char name[16];
    std::snprintf(name, sizeof name, "s%04d.bin", i);
    fs::create_hard_link(scan, in / name);
  }
  const pid_t pid = tulip::testing::spawn_tulip(
      {"upsample", "--input", in.str(), "--output", dense.string(), "--batch", "2", "--quiet"}, log);
  for (int k = 0; k < 3000 && results_in(dense) == 0; ++k) ::usleep(10000);
  return pid;
}

}  // namespace

TEST_F(EndToEnd, UpsampleFolderStoppedBySigintKeepsTheFinishedFiles) {
  tulip::testing::Scratch in, out;
  const fs::path dense = out.path() / "dense";
  const pid_t pid = long_upsample(bins_[0], in, dense, out / "log.txt");
  ASSERT_GT(results_in(dense), 0u) << read_file(out / "log.txt");
  ::kill(pid, SIGINT);
  EXPECT_EQ(tulip::testing::wait_exit(pid), 130) << read_file(out / "log.txt");
  EXPECT_TRUE(contains(read_file(out / "log.txt"), "stopped: the files finished so far are in " + dense.string()))
      << read_file(out / "log.txt");
  // Whole results only, the first ones in order, and nothing hidden left.
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dense)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  ASSERT_FALSE(names.empty());
  EXPECT_LT(names.size(), 1000u);
  for (size_t i = 0; i < names.size(); ++i) {
    char want[32];
    std::snprintf(want, sizeof want, "s%04zu.ply", i);
    EXPECT_EQ(names[i], want);
  }
  EXPECT_EQ(read_scan((dense / names.back()).string()).size(), read_scan((dense / names.front()).string()).size());
}

// SIGKILL (or the OOM killer) leaves the run's hidden folder of files not
// yet committed; the next run into the same folder removes it.
TEST_F(EndToEnd, UpsampleFolderKilledOutrightIsTidiedByTheNextRun) {
  tulip::testing::Scratch in, out, small;
  const fs::path dense = out.path() / "dense";
  const pid_t pid = long_upsample(bins_[0], in, dense, out / "log.txt");
  ASSERT_GT(results_in(dense), 0u) << read_file(out / "log.txt");
  ::kill(pid, SIGKILL);
  tulip::testing::wait_exit(pid);
  auto hidden = [&] {
    size_t n = 0;
    for (const auto& e : fs::directory_iterator(dense)) n += e.path().filename().string().rfind(".partial-", 0) == 0;
    return n;
  };
  EXPECT_EQ(hidden(), 1u);
  fs::copy_file(bins_[1], small / "t.bin");
  const CliRun r = tulip_cli("upsample --input " + small.str() + " --output " + dense.string() + " --quiet");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(hidden(), 0u);
  EXPECT_GT(read_scan((dense / "t.ply").string()).size(), 0u);
}

TEST_F(EndToEnd, UpsampleErrors) {
  tulip::testing::Scratch in, out;
  // Empty folder.
  CliRun r = tulip_cli("upsample --checkpoint " + ck_ + " --input " + in.path().string() + " --output " + (out / "o"));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_TRUE(contains(r.out, in.path().string() + ": no scan or range-image files")) << r.out;
  // Checkpoint sizes that do not fit the profile.
  r = tulip_cli("upsample --checkpoint " + ck_ + " --input " + bins_[0] + " --output " + (out / "o.ply") +
                " --profile durlar");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_TRUE(contains(r.out, ck_ + ": the model upsamples 16x1024 to 64x1024")) << r.out;
  EXPECT_FALSE(fs::exists(out / "o.ply"));
  // An output folder that does not exist: said before the model runs.
  r = tulip_cli("upsample --checkpoint " + ck_ + " --input " + bins_[0] + " --output " + (out / "no/o.ply"));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_TRUE(contains(r.out, out / "no/o.ply") && contains(r.out, "its folder " + (out / "no") + " does not exist"))
      << r.out;
  EXPECT_FALSE(contains(r.out, "rows from")) << r.out;
  // NaN in a range image.
  std::vector<float> v(16 * 1024, 10.f);
  v[5 * 1024 + 3] = std::nanf("");
  write_npy(in / "nan.npy", v.data(), {16, 1024});
  r = tulip_cli("upsample --checkpoint " + ck_ + " --input " + (in / "nan.npy") + " --output " + (out / "n.ply"));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_TRUE(contains(r.out, in / "nan.npy") && contains(r.out, "non-finite value at row 5, column 3")) << r.out;
  EXPECT_FALSE(fs::exists(out / "n.ply"));
  // A range image of a size the model does not take.
  write_npy(in / "wide.npy", v.data(), {8, 2048});
  r = tulip_cli("upsample --checkpoint " + ck_ + " --input " + (in / "wide.npy") + " --output " + (out / "w.ply"));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_TRUE(contains(r.out, "8x2048")) << r.out;
  // Output extension and --format disagree.
  r = tulip_cli("upsample --checkpoint " + ck_ + " --input " + bins_[0] + " --output " + (out / "o.ply") +
                " --format pcd");
  EXPECT_EQ(r.code, 2) << r.out;
}

TEST_F(EndToEnd, EvalWritesSummaryWithEveryMethod) {
  tulip::testing::Scratch out;
  const CliRun r = tulip_cli("eval --checkpoint " + ck_ + " --data " + data_ + " --profile kitti --out " +
                             (out / "e") + " --report --report-frames 1 --quiet");
  ASSERT_EQ(r.code, 0) << r.out;
  for (const char* m : {"tulip", "bilinear", "nearest", "bicubic"}) EXPECT_TRUE(contains(r.out, m)) << r.out;
  const auto j = nlohmann::json::parse(read_file(out / "e/summary.json"));
  EXPECT_EQ(j["frames"], 2);
  EXPECT_EQ(j["method_order"], (std::vector<std::string>{"tulip", "bilinear", "nearest", "bicubic"}));
  for (const char* m : {"tulip", "bilinear", "nearest", "bicubic"}) {
    ASSERT_TRUE(j["methods"].contains(m)) << m;
    EXPECT_EQ(j["methods"][m]["frames"], 2);
    EXPECT_TRUE(j["methods"][m]["all"]["mae_m"]["mean"].is_number()) << m;
    EXPECT_GT(j["methods"][m]["all"]["iou"]["mean"].get<double>(), 0.0) << m;
  }
  // The baselines differ from each other (they are really computed).
  EXPECT_NE(j["methods"]["bilinear"]["all"]["mae_m"]["mean"], j["methods"]["nearest"]["all"]["mae_m"]["mean"]);
  std::ifstream lines(out / "e/frames.jsonl");
  std::string line;
  int n = 0;
  while (std::getline(lines, line)) {
    const auto f = nlohmann::json::parse(line);
    EXPECT_TRUE(f["methods"].contains("tulip"));
    ++n;
  }
  EXPECT_EQ(n, 2);
  EXPECT_TRUE(fs::exists(out / "e/index.html"));
}

// `frames` hard links to the fixture's validation frames in dir/many/val.
std::string many_frames(const tulip::testing::Scratch& dir, const std::string& data, size_t frames) {
  const fs::path val = dir.path() / "many/val";
  fs::create_directories(val);
  std::vector<fs::path> have;
  for (const auto& e : fs::directory_iterator(fs::path(data) / "val")) have.push_back(e.path());
  std::sort(have.begin(), have.end());
  for (size_t i = 0; i < frames; ++i) fs::create_hard_link(have[i % have.size()], val / strprintf("%05zu.npy", i));
  return (dir.path() / "many").string();
}

// `tulip eval ARGS` sent SIGINT once its first batch is done; its exit code.
int eval_stopped_after_a_batch(const std::vector<std::string>& args, const std::string& log) {
  const pid_t pid = tulip::testing::spawn_tulip(args, log);
  for (int k = 0; k < 6000 && !contains(read_file(log), "eval: "); ++k)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  ::kill(pid, SIGINT);
  return tulip::testing::wait_exit(pid);
}

// Ctrl-C in a long evaluation: the table and the files cover the frames
// evaluated so far, say so, and the exit code is 130.
TEST_F(EndToEnd, EvalStoppedBySigintReportsTheFramesSoFar) {
  tulip::testing::Scratch scratch;
  const size_t n = 4000;  // minutes of work
  const std::string log = scratch / "log.txt";
  const int code = eval_stopped_after_a_batch({"eval", "--data", many_frames(scratch, data_, n), "--profile", "kitti",
                                               "--method", "bilinear", "--batch", "4", "--out", scratch / "e"},
                                              log);
  EXPECT_EQ(code, 130) << read_file(log);
  const std::string said = read_file(log);
  EXPECT_TRUE(contains(said, "(stopped: of 4000)")) << said;
  const auto j = nlohmann::json::parse(read_file(scratch / "e/summary.json"));
  EXPECT_EQ(j["stopped"], true);
  EXPECT_EQ(j["frames_asked"], n);
  const size_t done = j["frames"].get<size_t>();
  EXPECT_GE(done, 4u);
  EXPECT_LT(done, n);
  EXPECT_EQ(done % 4, 0u);  // whole batches
  EXPECT_EQ(j["methods"]["bilinear"]["frames"].get<size_t>(), done);
  EXPECT_TRUE(contains(said, "stopped: the results cover the first " + std::to_string(done) + " of 4000 frames")) << said;
  std::ifstream lines(scratch / "e/frames.jsonl");
  size_t count = 0;
  for (std::string line; std::getline(lines, line);) ++count;
  EXPECT_EQ(count, done);
}

// With the model's MC passes the stop comes at its next network call (80
// passes, 8 a call, about a second a frame here): the batch in hand is
// dropped, so a run stopped in its second batch covers the first one only.
TEST_F(EndToEnd, EvalWithMcStopsAtTheNextNetworkCall) {
  tulip::testing::Scratch scratch;
  const std::string log = scratch / "log.txt";
  const int code = eval_stopped_after_a_batch({"eval", "--data", many_frames(scratch, data_, 40), "--profile", "kitti",
                                               "--checkpoint", ck_, "--mc", "80", "--batch", "1", "--out",
                                               scratch / "e"},
                                              log);
  EXPECT_EQ(code, 130) << read_file(log);
  const auto j = nlohmann::json::parse(read_file(scratch / "e/summary.json"));
  EXPECT_EQ(j["stopped"], true);
  EXPECT_EQ(j["frames"], 1) << read_file(log);
  EXPECT_EQ(j["methods"]["tulip"]["frames"], 1);
}

// summary.json marks a complete set: an earlier one goes first, the new one
// last, so a run that fails while writing leaves none beside the new files.
TEST_F(EndToEnd, EvalThatFailsWhileWritingLeavesNoSummary) {
  tulip::testing::Scratch out;
  const std::string cmd = "eval --data " + data_ + " --profile kitti --method bilinear --frames 1 --out " + (out / "e");
  CliRun r = tulip_cli(cmd + " --quiet");
  ASSERT_EQ(r.code, 0) << r.out;
  ASSERT_TRUE(fs::exists(out / "e/summary.json"));
  fs::create_directories(out / "e/index.html/in_the_way");  // the report cannot be written
  r = tulip_cli(cmd + " --report --quiet");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_TRUE(contains(r.out, out / "e/index.html")) << r.out;
  EXPECT_FALSE(fs::exists(out / "e/summary.json"));
  fs::remove_all(out / "e/index.html");
  r = tulip_cli(cmd + " --report --quiet");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(fs::exists(out / "e/summary.json") && fs::exists(out / "e/index.html"));
  // An output folder that cannot be made: said before any frame is evaluated.
  tulip::testing::write_bytes(out / "file", "x");
  r = tulip_cli("eval --data " + data_ + " --profile kitti --method bilinear --out " + (out / "file/e"));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_TRUE(contains(r.out, out / "file/e") && contains(r.out, "cannot create the output folder")) << r.out;
  EXPECT_FALSE(contains(r.out, "frames")) << r.out;
}

TEST_F(EndToEnd, EvalBaselinesOnlyWithoutCheckpoint) {
  tulip::testing::Scratch out;
  CliRun r = tulip_cli("eval --data " + data_ + " --profile kitti --method bilinear --frames 1 --out " + (out / "b") +
                       " --quiet");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto j = nlohmann::json::parse(read_file(out / "b/summary.json"));
  EXPECT_EQ(j["method_order"], (std::vector<std::string>{"bilinear"}));
  EXPECT_EQ(j["frames"], 1);
  EXPECT_TRUE(contains(r.out, "2.0892")) << r.out;  // the paper's kitti bilinear row printed beside
  EXPECT_TRUE(contains(r.out, "its bilinear rows do not reproduce")) << r.out;  // with the warning
  // tulip without a checkpoint, for a profile no model ships for.
  r = tulip_cli("eval --data " + data_ + " --profile durlar --method tulip");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_TRUE(contains(r.out, "no model ships for profile 'durlar'")) << r.out;
  r = tulip_cli("eval --data " + data_ + " --profile kitti --method cubic");
  EXPECT_EQ(r.code, 2) << r.out;
}

namespace cli_infer_test {

// Without --checkpoint, eval and upsample run the model shipped for the profile.
TEST_F(EndToEnd, ShippedModelWithoutCheckpoint) {
  tulip::testing::Scratch out;
  CliRun r = tulip_cli("eval --data " + data_ + " --profile kitti --frames 1 --out " + (out / "e") + " --quiet");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(contains(r.out, "kitti-sim.pth (shipped for profile kitti)")) << r.out;
  const auto j = nlohmann::json::parse(read_file(out / "e/summary.json"));
  EXPECT_EQ(j["method_order"], (std::vector<std::string>{"tulip", "bilinear", "nearest", "bicubic"}));
  EXPECT_EQ(fs::path(j["checkpoint"].get<std::string>()).filename(), "kitti-sim.pth");
  r = tulip_cli("upsample --input " + bins_[0] + " --output " + (out / "u.ply"));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(contains(r.out, "kitti-sim.pth (shipped for profile kitti)")) << r.out;
  EXPECT_GT(read_scan(out / "u.ply").size(), 30000u);
  // By name, from any folder.
  r = tulip_cli("upsample --checkpoint kitti-sim --input " + bins_[0] + " --output " + (out / "n.ply"));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(read_scan(out / "n.ply").size(), read_scan(out / "u.ply").size());
}

// --fields reads a raw .bin of another layout exactly as the same scan in KITTI's.
TEST_F(EndToEnd, UpsampleReadsBinLayoutsWithFields) {
  tulip::testing::Scratch out;
  WriteOptions w;
  w.bin_fields = "ixyz";
  write_scan(out / "ixyz.bin", read_scan(bins_[0]), w);
  CliRun r = tulip_cli("upsample --checkpoint " + ck_ + " --input " + bins_[0] + " --output " + (out / "a.ply"));
  ASSERT_EQ(r.code, 0) << r.out;
  r = tulip_cli("upsample --checkpoint " + ck_ + " --input " + (out / "ixyz.bin") + " --fields ixyz --output " +
                (out / "b.ply"));
  ASSERT_EQ(r.code, 0) << r.out;
  const PointCloud a = read_scan(out / "a.ply"), b = read_scan(out / "b.ply");
  ASSERT_EQ(a.size(), b.size());
  for (size_t k = 0; k < a.size(); k += 997) {
    EXPECT_EQ(a.points[k].x, b.points[k].x);
    EXPECT_EQ(a.points[k].z, b.points[k].z);
  }
  r = tulip_cli("upsample --checkpoint " + ck_ + " --input " + (out / "ixyz.bin") + " --fields xyzq --output " +
                (out / "c.ply"));
  EXPECT_EQ(r.code, 2) << r.out;  // not a layout
  EXPECT_FALSE(fs::exists(out / "c.ply"));
}

}  // namespace cli_infer_test
