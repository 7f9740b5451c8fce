// Temporary dataset folders for the data tests.
#pragma once
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "lidar/npy.h"

namespace tulip_test {

namespace fs = std::filesystem;

// A fresh folder, removed afterwards; named after the test, the process (runs
// from several build folders may overlap) and a counter (a test may hold several).
class TempDir {
 public:
  TempDir() {
    static int count = 0;
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = fs::temp_directory_path() / (std::string("tulip_data_") + info->test_suite_name() + "_" + info->name() +
                                         "_" + std::to_string(getpid()) + "_" + std::to_string(count++));
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() { fs::remove_all(path_); }
  const fs::path& path() const { return path_; }
  std::string str() const { return path_.string(); }

 private:
  fs::path path_;
};

// Writes rows x cols (x 2 when `intensity`) float32 .npy with range value(r, c)
// and intensity -1, creating the folders.
inline void write_image(const fs::path& p, int rows, int cols, const std::function<float(int, int)>& value,
                        bool intensity = true) {
  fs::create_directories(p.parent_path());
  const size_t ch = intensity ? 2 : 1;
  std::vector<float> v(size_t(rows) * cols * ch);
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < cols; ++c) {
      v[(size_t(r) * cols + c) * ch] = value(r, c);
      if (intensity) v[(size_t(r) * cols + c) * ch + 1] = -1.f;
    }
  std::vector<size_t> shape = {size_t(rows), size_t(cols)};
  if (intensity) shape.push_back(2);
  tulip::write_npy(p.string(), v.data(), shape);
}

// A distinct range per (frame, row, col), inside every profile's valid interval.
inline float pattern(int frame, int r, int c) { return 3.f + 0.5f * frame + 0.25f * r + 0.001f * c; }

}  // namespace tulip_test
