#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "util/config_file.h"
#include "util/error.h"

using namespace tulip;
namespace fs = std::filesystem;

TEST(ConfigFile, YamlScalarsGetJsonTypes) {
  auto j = yaml_to_json(
      "epochs: 600\nlr: 5.0e-4\nroll: true\nname: run-1\nquoted: \"42\"\nlow: [16, 1024]\nnothing: ~\n"
      "model_config:\n  depths:\n    - 2\n    - 2\n  log_transform: false\n",
      "t.yaml");
  EXPECT_EQ(j["epochs"], 600);
  EXPECT_TRUE(j["epochs"].is_number_integer());
  EXPECT_DOUBLE_EQ(j["lr"].get<double>(), 5e-4);
  EXPECT_EQ(j["roll"], true);
  EXPECT_EQ(j["name"], "run-1");
  EXPECT_EQ(j["quoted"], "42");  // quoted scalars stay strings
  EXPECT_EQ(j["low"], nlohmann::json::array({16, 1024}));
  EXPECT_TRUE(j["nothing"].is_null());
  EXPECT_EQ(j["model_config"]["depths"], nlohmann::json::array({2, 2}));
  EXPECT_EQ(j["model_config"]["log_transform"], false);
}

TEST(ConfigFile, PicksTheParserByExtensionAndNamesTheFileOnErrors) {
  const fs::path dir = fs::temp_directory_path() / ("tulip_cfg_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const auto yaml = (dir / "run.yml").string(), json = (dir / "run.json").string(), bad = (dir / "bad.yaml").string();
  std::ofstream(yaml) << "batch: 8\n";
  std::ofstream(json) << "{\"batch\": 8}";
  std::ofstream(bad) << "batch: [8\n";
  EXPECT_EQ(read_config_file(yaml), read_config_file(json));
  try {
    read_config_file(bad);
    FAIL() << "no error";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find(bad), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("YAML"), std::string::npos) << e.what();
  }
  EXPECT_THROW(read_config_file((dir / "missing.yaml").string()), DataError);
  fs::remove_all(dir);
}
