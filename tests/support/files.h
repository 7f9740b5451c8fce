// Fixture paths, file contents and error checks shared by the tests.
#pragma once
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <set>
#include <string>

#include "util/atomic_file.h"
#include "util/error.h"

namespace tulip::testing {

// A file of the reference fixtures copied into tests/fixtures.
inline std::string fixture(const std::string& relative) { return std::string(TULIP_FIXTURES) + "/" + relative; }

inline std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

inline void write_bytes(const std::string& path, const std::string& bytes) { write_atomic(path, bytes); }

// The names in a folder, hidden ones included.
inline std::set<std::string> names_in(const std::filesystem::path& dir) {
  std::set<std::string> names;
  for (const auto& e : std::filesystem::directory_iterator(dir)) names.insert(e.path().filename().string());
  return names;
}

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

}  // namespace tulip::testing
