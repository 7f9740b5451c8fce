// A miniature `tulip demo`: the whole pipeline stays wired.
#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <thread>
#include <nlohmann/json.hpp>

#include "tests/support/cli.h"
#include "tests/support/scratch.h"

using tulip::testing::CliRun;
using tulip::testing::tulip_cli;

namespace fs = std::filesystem;

namespace {
fs::path demo_dir(const std::string& name) {
  const fs::path out = tulip::testing::fresh_path(name);
  fs::remove_all(out);
  return out;
}

std::string mini_demo(const fs::path& out) {
  return "demo --out " + out.string() + " --minutes 0.05 --train 4 --val 2 --batch 2 --embed-dim 8 --report-frames 1 --quiet";
}

std::string text_of(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

nlohmann::json summary(const fs::path& out) {
  std::ifstream in(out / "summary.json");
  return nlohmann::json::parse(in);
}
}  // namespace

TEST(Demo, MiniatureRunWritesTheReportAndSummary) {
  const fs::path out = demo_dir("demo_test");
  const CliRun first = tulip_cli(mini_demo(out));
  ASSERT_EQ(first.code, 0) << first.out;
  EXPECT_TRUE(fs::exists(out / "report" / "index.html"));
  EXPECT_TRUE(fs::exists(out / "run" / "last.pth"));
  const auto j = summary(out);
  for (auto protocol : {"official", "valid"})
    for (auto method : {"tulip", "bilinear", "nearest", "untrained"})
      EXPECT_TRUE(j[protocol]["methods"].contains(method)) << protocol << " " << method;
  EXPECT_NE(first.out.find("bilinear frame by frame: tulip better on MAE"), std::string::npos) << first.out;
  // It ends with the real scan that ships: demo net and shipped model beside bilinear.
  EXPECT_NE(first.out.find("a real scan: "), std::string::npos) << first.out;
  EXPECT_NE(first.out.find("kitti_000000.bin"), std::string::npos) << first.out;
  for (auto method : {"bilinear", "demo net", "shipped"})
    EXPECT_TRUE(j["real_scan"]["methods"].contains(method)) << method;
  EXPECT_EQ(j["real_scan"]["frames"], 1);
  EXPECT_TRUE(fs::exists(out / "report_real" / "index.html"));
  // The shipped model beats bilinear on this real scan (what the README reports).
  const auto& real = j["real_scan"]["methods"];
  EXPECT_LT(real["shipped"]["all"]["mae_m"]["mean"].get<double>(), real["bilinear"]["all"]["mae_m"]["mean"].get<double>());
  // The second run reuses the dataset and the network.
  const CliRun second = tulip_cli(mini_demo(out));
  ASSERT_EQ(second.code, 0) << second.out;
  EXPECT_NE(second.out.find("reusing the simulated dataset"), std::string::npos) << second.out;
  EXPECT_NE(second.out.find("reusing the trained network"), std::string::npos) << second.out;
  fs::remove_all(out);
}

// --mc adds the paper's Monte-Carlo dropout row; it samples drop path, so it
// differs from the plain forward of the same network.
TEST(Demo, MonteCarloRowSamplesTheDropPathNetwork) {
  const fs::path out = demo_dir("demo_mc_test");
  const CliRun refused = tulip_cli(mini_demo(out) + " --mc 3");
  EXPECT_NE(refused.code, 0) << "--mc without drop path";
  EXPECT_NE(refused.out.find("--mc needs --drop-path > 0"), std::string::npos) << refused.out;
  const CliRun run = tulip_cli(mini_demo(out) + " --drop-path 0.3 --mc 3");
  ASSERT_EQ(run.code, 0) << run.out;
  const auto j = summary(out);
  for (auto protocol : {"official", "valid"}) {
    const auto& m = j[protocol]["methods"];
    ASSERT_TRUE(m.contains("tulip MC3")) << protocol;
    EXPECT_NE(m["tulip MC3"]["all"]["mae_m"]["mean"].get<double>(), m["tulip"]["all"]["mae_m"]["mean"].get<double>())
        << protocol;
  }
  fs::remove_all(out);
}

// Ctrl-C while the demo evaluates: exit 130 saying the trained network is
// kept, and no summary of part of the frames.
TEST(Demo, StoppedWhileEvaluatingKeepsTheNetworkAndWritesNoSummary) {
  const fs::path out = demo_dir("demo_stop_test");
  fs::create_directories(out);
  const std::string log = (out / "log.txt").string();
  const pid_t pid = tulip::testing::spawn_tulip({"demo", "--out", (out / "d").string(), "--minutes", "0.05", "--train",
                                                 "4", "--val", "12", "--batch", "2", "--embed-dim", "8"},
                                                log);
  for (int k = 0; k < 12000 && text_of(log).find("[3/5]") == std::string::npos; ++k)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  ::kill(pid, SIGINT);
  EXPECT_EQ(tulip::testing::wait_exit(pid), 130);
  const std::string said = text_of(log);
  EXPECT_NE(said.find("stopped: the trained network is kept; run `tulip demo` again to evaluate it"), std::string::npos)
      << said;
  EXPECT_FALSE(fs::exists(out / "d/summary.json"));
  EXPECT_TRUE(fs::exists(out / "d/tulip.pth"));
  fs::remove_all(out);
}
