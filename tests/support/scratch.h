// Scratch folders of the tests: one per test object, or one per name that
// lives until the test process exits (shared by a binary's tests).
#pragma once
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <string>
#include <vector>

namespace tulip::testing {

namespace fs = std::filesystem;

// A fresh folder named after the test, the process (runs from several build
// folders may overlap) and a counter (a test may hold several); removed with the object.
class Scratch {
 public:
  Scratch() {
    static int count = 0;
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    const std::string test = info ? std::string(info->test_suite_name()) + "_" + info->name() : "global";
    path_ = fs::temp_directory_path() /
            ("tulip_" + test + "_" + std::to_string(::getpid()) + "_" + std::to_string(count++));
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~Scratch() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  Scratch(const Scratch&) = delete;
  Scratch& operator=(const Scratch&) = delete;

  const fs::path& path() const { return path_; }
  std::string str() const { return path_.string(); }
  std::string operator/(const std::string& name) const { return (path_ / name).string(); }
  // Entries in the folder (temporaries included).
  size_t count() const {
    size_t n = 0;
    for (auto& e : fs::directory_iterator(path_)) n += !e.path().empty();
    return n;
  }

 private:
  fs::path path_;
};

// `p`, removed when the test process exits.
inline fs::path remove_at_exit(const fs::path& p) {
  struct Folders {
    std::vector<fs::path> paths;
    ~Folders() {
      std::error_code ec;
      for (const auto& q : paths) fs::remove_all(q, ec);
    }
  };
  static Folders folders;
  folders.paths.push_back(p);
  return p;
}

// A path `name` of this process that does not exist yet (for commands that
// create their output folder), removed when the process exits.
inline fs::path fresh_path(const std::string& name) {
  fs::path p = remove_at_exit(fs::temp_directory_path() / ("tulip_" + name + "_" + std::to_string(::getpid())));
  fs::remove_all(p);
  return p;
}

// The same folder, created empty.
inline fs::path scratch(const std::string& name) {
  fs::path p = fresh_path(name);
  fs::create_directories(p);
  return p;
}

}  // namespace tulip::testing
