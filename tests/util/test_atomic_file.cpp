// read_file and write_atomic (util/atomic_file.h): every byte back, from
// regular files of any size and from pipes; folders and missing files are
// errors naming the path.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <string>
#include <thread>

#include "util/atomic_file.h"
#include "util/error.h"

using namespace tulip;
namespace fs = std::filesystem;

namespace {

std::string bytes_of(size_t n) {
  std::string s(n, '\0');
  for (size_t i = 0; i < n; ++i) s[i] = char((i * 131 + 7) % 251);
  return s;
}

fs::path scratch(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("tulip_test_atomic_file_" + std::to_string(getpid()));
  fs::create_directories(d);
  return d / name;
}

}  // namespace

TEST(ReadFile, GivesEveryByteOfFilesOfAnySize) {
  for (size_t n : {size_t(0), size_t(1), size_t(4095), size_t(65536), size_t(3) << 20}) {
    const std::string path = scratch("f" + std::to_string(n)).string(), want = bytes_of(n);
    write_atomic(path, want);
    EXPECT_EQ(read_file(path), want) << n << " bytes";
  }
}

TEST(ReadFile, ReadsPipesOfUnknownSize) {
  const std::string path = scratch("fifo").string();
  std::remove(path.c_str());
  ASSERT_EQ(::mkfifo(path.c_str(), 0600), 0);
  const std::string want = bytes_of(300000);  // several chunks
  std::thread writer([&] {
    FILE* f = std::fopen(path.c_str(), "wb");
    if (!f) return;
    std::fwrite(want.data(), 1, want.size(), f);
    std::fclose(f);
  });
  const std::string got = read_file(path);
  writer.join();
  EXPECT_EQ(got.size(), want.size());
  EXPECT_TRUE(got == want);
}

TEST(ReadFile, FoldersAndMissingFilesAreErrorsNamingThePath) {
  const fs::path dir = scratch("a_folder");
  fs::create_directories(dir);
  for (const std::string& p : {dir.string(), scratch("missing.bin").string()}) {
    try {
      read_file(p);
      ADD_FAILURE() << p << " was read";
    } catch (const DataError& e) {
      EXPECT_NE(std::string(e.what()).find(p), std::string::npos) << e.what();
    }
  }
  fs::remove_all(dir.parent_path());
}

TEST(WriteAtomic, WritesPiecesInOrderStraightFromTheirMemory) {
  // More pieces than one gather write takes (IOV_MAX is 1024), empty ones
  // among them, and one of several MiB.
  const std::string big = bytes_of(size_t(5) << 20);
  std::vector<std::string> small;
  for (size_t i = 0; i < 3000; ++i) small.push_back(bytes_of(i % 7).substr(0, i % 5));
  std::vector<ByteSpan> parts;
  std::string want;
  for (size_t i = 0; i < small.size(); ++i) {
    parts.push_back({small[i].data(), small[i].size()});
    want += small[i];
    if (i == 1500) {
      parts.push_back({big.data(), big.size()});
      want += big;
    }
  }
  const fs::path dir = scratch("pieces");
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string path = (dir / "out.bin").string();
  write_atomic(path, parts);
  EXPECT_TRUE(read_file(path) == want);
  write_atomic(path, std::vector<ByteSpan>{});  // nothing: an empty file replaces it
  EXPECT_EQ(read_file(path), "");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1);  // no temporaries
  const std::string nowhere = (dir / "no/such/dir/out.bin").string();
  try {
    write_atomic(nowhere, parts);
    ADD_FAILURE() << nowhere << " was written";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find(nowhere + ": cannot open for writing"), std::string::npos) << e.what();
  }
  fs::remove_all(dir.parent_path());
}
