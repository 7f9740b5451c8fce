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
