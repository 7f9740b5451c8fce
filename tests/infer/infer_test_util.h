// Shared pieces of the infer tests: tiny networks and scratch folders.
#pragma once
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <string>

#include "model/config.h"
#include "model/tulip.h"

namespace tulip_infer_test {

namespace fs = std::filesystem;

// A two-stage TULIP small enough for CPU tests; the reference's structure
// (window 2x8, patch 1x4, circular padding, unmerging, pixel shuffle, log).
inline tulip::ModelConfig tiny_config(tulip::Size2 low = {16, 1024}, tulip::Size2 high = {64, 1024},
                                      double drop_path = 0.1, double drop = 0.0) {
  tulip::ModelConfig c = tulip::preset("tulip_base", low, high);
  c.embed_dim = 8;
  c.depths = {2, 2};
  c.num_heads = {1, 2};
  c.drop_path_rate = drop_path;
  c.drop_rate = drop;
  c.attn_drop_rate = drop;
  return c;
}

// A fresh folder named after the test and process, removed afterwards.
class Scratch {
 public:
  Scratch() {
    static int n = 0;
    const auto* t = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = fs::temp_directory_path() / ("tulip_infer_" + std::string(t->test_suite_name()) + "_" + t->name() + "_" +
                                         std::to_string(getpid()) + "_" + std::to_string(n++));
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~Scratch() { fs::remove_all(path_); }
  std::string operator/(const std::string& name) const { return (path_ / name).string(); }
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

}  // namespace tulip_infer_test
