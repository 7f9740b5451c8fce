#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "util/config_file.h"
#include "util/error.h"
#include "tests/support/scratch.h"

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
  const fs::path dir = tulip::testing::fresh_path("cfg");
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

// Found by fuzz_config: an integer beyond 64 bits threw std::out_of_range
// out of the reader. It reads as a number, as JSON does.
TEST(ConfigFile, YamlIntegersBeyond64BitsAreNumbers) {
  const auto j = yaml_to_json("big: 8888888888888888888888888888888888\nneg: -99999999999999999999\n", "t.yaml");
  EXPECT_TRUE(j["big"].is_number_float());
  EXPECT_DOUBLE_EQ(j["big"].get<double>(), 8888888888888888888888888888888888.0);
  EXPECT_DOUBLE_EQ(j["neg"].get<double>(), -99999999999999999999.0);
  EXPECT_EQ(yaml_to_json("a: 9223372036854775807\n", "t.yaml")["a"], 9223372036854775807LL);
}

// Number forms are told apart as the YAML core schema does (quoted or not a
// number: a string).
TEST(ConfigFile, YamlNumberFormsAndWhatStaysAString) {
  const auto j = yaml_to_json(
      "a: 5\nb: +5\nc: -5\nd: 5.\ne: .5\nf: 1e5\ng: 1E+5\nh: -1.5e-3\n"
      "s1: .\ns2: +\ns3: 1e\ns4: e5\ns5: 1.2.3\ns6: 0x10\ns7: 1_000\ns8: .inf\ns9: 12a\ns10: 1e5x\n",
      "t.yaml");
  for (const char* k : {"a", "b", "c"}) EXPECT_TRUE(j[k].is_number_integer()) << k;
  EXPECT_EQ(j["b"], 5);
  EXPECT_EQ(j["c"], -5);
  for (const char* k : {"d", "e", "f", "g", "h"}) EXPECT_TRUE(j[k].is_number_float()) << k;
  EXPECT_DOUBLE_EQ(j["e"].get<double>(), 0.5);
  EXPECT_DOUBLE_EQ(j["g"].get<double>(), 1e5);
  EXPECT_DOUBLE_EQ(j["h"].get<double>(), -1.5e-3);
  for (const char* k : {"s1", "s2", "s3", "s4", "s5", "s6", "s7", "s8", "s9", "s10"}) EXPECT_TRUE(j[k].is_string()) << k;
  EXPECT_EQ(j["s8"], ".inf");
}

// Found by fuzz_config: a scalar of 19,700 digits overflowed the stack (the
// number patterns were matched with std::regex, which recurses per
// character). A megabyte scalar reads; a number beyond a double's range is
// an error naming the file, as in JSON.
TEST(ConfigFile, LongYamlScalarsReadAndHugeNumbersAreErrors) {
  const std::string mega(1 << 20, '7');
  const auto j = yaml_to_json("word: " + std::string(1 << 20, 'x') + "\nfrac: 0." + mega + "\n", "t.yaml");
  EXPECT_EQ(j["word"].get<std::string>().size(), size_t(1) << 20);
  EXPECT_NEAR(j["frac"].get<double>(), 0.7777777, 1e-6);
  for (const std::string& bad : {"n: " + mega + "\n", std::string("n: 1e999\n"), "n: -" + mega + ".5\n"}) {
    try {
      yaml_to_json(bad, "big.yaml");
      FAIL() << "no error for " << bad.substr(0, 20);
    } catch (const DataError& e) {
      EXPECT_NE(std::string(e.what()).find("big.yaml"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("number out of range"), std::string::npos) << e.what();
    }
  }
}
