#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>

#include "lidar/npy.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "tests/support/scratch.h"

namespace fs = std::filesystem;
using namespace tulip;

TEST(Npy, RoundTripAndFixtureRead) {
  std::vector<float> v = {1, 2, 3, 4, 5, 6};
  auto dir = tulip::testing::fresh_path("npy_test");
  fs::create_directories(dir);
  auto p = (dir / "a.npy").string();
  write_npy(p, v.data(), {2, 3});
  auto a = read_npy(p);
  ASSERT_EQ(a.shape, (std::vector<size_t>{2, 3}));
  EXPECT_EQ(a.data, v);
  auto f = read_npy(std::string(TULIP_FIXTURES) + "/projection/kitti_image_64x1024.npy");
  EXPECT_EQ(f.shape, (std::vector<size_t>{64, 1024}));
}

TEST(Npy, FortranOrderAndHalf) {
  // 2x3 float16 Fortran array [[1,2,3],[4,5,6]] stored column-major.
  std::string h = "{'descr': '<f2', 'fortran_order': True, 'shape': (2, 3), }";
  while ((10 + h.size() + 1) % 64) h += ' ';
  h += '\n';
  std::string b = std::string("\x93NUMPY\x01\x00", 8);
  b += char(h.size());
  b += char(0);
  b += h;
  const uint16_t vals[] = {0x3c00, 0x4400, 0x4000, 0x4500, 0x4200, 0x4600};  // 1,4,2,5,3,6
  b.append(reinterpret_cast<const char*>(vals), sizeof(vals));
  auto a = parse_npy(b, "mem.npy");
  EXPECT_EQ(a.data, (std::vector<float>{1, 2, 3, 4, 5, 6}));
}

TEST(Npy, BadInputNamesFile) {
  try {
    parse_npy("garbage", "x.npy");
    FAIL();
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("x.npy: not a .npy file"), std::string::npos);
  }
  std::vector<float> v(4, 1.f);
  auto full = encode_npy(v.data(), {4});
  EXPECT_THROW(parse_npy(full.substr(0, full.size() - 2), "t.npy"), DataError);
  EXPECT_THROW(parse_npy(full + "xx", "t.npy"), DataError);
}

TEST(AtomicFile, FailureLeavesNothing) {
  auto dir = tulip::testing::fresh_path("atomic_test");
  fs::remove_all(dir);
  fs::create_directories(dir);
  auto p = (dir / "out.bin").string();
  EXPECT_THROW(write_atomic(p, [](std::ostream&) { throw DataError("boom"); }), DataError);
  EXPECT_TRUE(fs::is_empty(dir));
  EXPECT_THROW(write_atomic((dir / "no/such/dir/x").string(), std::string("abc")), DataError);
}
