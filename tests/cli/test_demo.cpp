// A miniature `tulip demo`: the whole pipeline stays wired.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

namespace fs = std::filesystem;

TEST(Demo, MiniatureRunWritesTheReportAndSummary) {
  const fs::path out = fs::temp_directory_path() / ("tulip_demo_test_" + std::to_string(::getpid()));
  fs::remove_all(out);
  const std::string cmd = std::string(TULIP_BINARY) + " demo --out " + out.string() +
                          " --minutes 0.05 --train 4 --val 2 --batch 2 --embed-dim 8 --report-frames 1 --quiet > " +
                          (out.string() + ".log") + " 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << std::ifstream(out.string() + ".log").rdbuf();
  EXPECT_TRUE(fs::exists(out / "report" / "index.html"));
  EXPECT_TRUE(fs::exists(out / "run" / "last.pth"));
  std::ifstream in(out / "summary.json");
  auto j = nlohmann::json::parse(in);
  for (auto protocol : {"official", "valid"})
    for (auto method : {"tulip", "bilinear", "nearest", "untrained"})
      EXPECT_TRUE(j[protocol]["methods"].contains(method)) << protocol << " " << method;
  {
    std::ifstream first(out.string() + ".log");
    std::string text((std::istreambuf_iterator<char>(first)), {});
    EXPECT_NE(text.find("bilinear frame by frame: tulip better on MAE"), std::string::npos) << text;
  }
  // The second run reuses the dataset and the network.
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  std::ifstream log(out.string() + ".log");
  std::string text((std::istreambuf_iterator<char>(log)), {});
  EXPECT_NE(text.find("reusing the simulated dataset"), std::string::npos) << text;
  EXPECT_NE(text.find("reusing the trained network"), std::string::npos) << text;
  fs::remove_all(out);
}

// --mc adds the paper's Monte-Carlo dropout row; it samples drop path, so it
// differs from the plain forward of the same network.
TEST(Demo, MonteCarloRowSamplesTheDropPathNetwork) {
  const fs::path out = fs::temp_directory_path() / ("tulip_demo_mc_test_" + std::to_string(::getpid()));
  fs::remove_all(out);
  const std::string base = std::string(TULIP_BINARY) + " demo --out " + out.string() +
                           " --minutes 0.05 --train 4 --val 2 --batch 2 --embed-dim 8 --report-frames 1 --quiet";
  const std::string log = out.string() + ".log";
  EXPECT_NE(std::system((base + " --mc 3 > " + log + " 2>&1").c_str()), 0) << "--mc without drop path";
  {
    std::ifstream refused(log);
    std::string text((std::istreambuf_iterator<char>(refused)), {});
    EXPECT_NE(text.find("--mc needs --drop-path > 0"), std::string::npos) << text;
  }
  ASSERT_EQ(std::system((base + " --drop-path 0.3 --mc 3 > " + log + " 2>&1").c_str()), 0)
      << std::ifstream(log).rdbuf();
  std::ifstream in(out / "summary.json");
  auto j = nlohmann::json::parse(in);
  for (auto protocol : {"official", "valid"}) {
    const auto& m = j[protocol]["methods"];
    ASSERT_TRUE(m.contains("tulip MC3")) << protocol;
    EXPECT_NE(m["tulip MC3"]["all"]["mae_m"]["mean"].get<double>(), m["tulip"]["all"]["mae_m"]["mean"].get<double>())
        << protocol;
  }
  fs::remove_all(out);
  fs::remove(log);
}
