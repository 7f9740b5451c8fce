// Helpers shared by the lidar tests: scratch folders and error checks.
#pragma once
#include <gtest/gtest.h>
#include <stdlib.h>

#include <filesystem>
#include <functional>
#include <string>

#include "util/atomic_file.h"
#include "util/error.h"

namespace tulip::testing {

// A fresh folder under $TMPDIR, removed at the end of the test.
struct ScratchDir {
  std::string path;
  ScratchDir() {
    std::string tmpl = (std::filesystem::temp_directory_path() / "tulip_lidar_XXXXXX").string();
    path = ::mkdtemp(tmpl.data());
  }
  ~ScratchDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
  std::string operator/(const std::string& name) const { return path + "/" + name; }
  // Names of the entries in the folder (temporaries included).
  size_t count() const {
    size_t n = 0;
    for (auto& e : std::filesystem::directory_iterator(path)) n += bool(e.path().string().size());
    return n;
  }
};

// `fn` must throw E whose message names `path` and contains `what`.
template <class E = DataError>
void expect_error(const std::function<void()>& fn, const std::string& path, const std::string& what) {
  try {
    fn();
    ADD_FAILURE() << "no error for " << path << " (expected '" << what << "')";
  } catch (const E& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(path), std::string::npos) << "message does not name the file: " << msg;
    EXPECT_NE(msg.find(what), std::string::npos) << "message lacks '" << what << "': " << msg;
  }
}

inline void write_bytes(const std::string& path, const std::string& bytes) { write_atomic(path, bytes); }

}  // namespace tulip::testing
