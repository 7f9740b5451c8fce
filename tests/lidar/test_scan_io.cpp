// Scan and range-image files: round trips, foreign layouts, bad input
// (PCD in test_pcd.cpp, raw .bin layouts in test_bin_layouts.cpp).
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "lidar/npy.h"
#include "lidar/scan_formats.h"
#include "lidar/scan_io.h"
#include "util/atomic_file.h"
#include "tests/lidar/lidar_test_util.h"

using namespace tulip;
using tulip::testing::expect_error;
using tulip::testing::Scratch;
using tulip::testing::write_bytes;

namespace {

const std::string kDir = std::string(TULIP_FIXTURES) + "/projection/";

PointCloud sample_cloud(bool intensity, size_t n = 257) {
  PointCloud c;
  c.has_intensity = intensity;
  for (size_t i = 0; i < n; ++i) {
    const float t = float(i);
    c.points.push_back({std::sin(t) * 10.f + 0.123456789f, std::cos(t) * 7.f - 1e-7f * t, t * 0.001f - 1.7f,
                        intensity ? float(i % 100) / 99.f : 0.f});
  }
  return c;
}

void expect_same(const PointCloud& a, const PointCloud& b) {
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(a.has_intensity, b.has_intensity);
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a.points[i].x, b.points[i].x) << i;
    EXPECT_EQ(a.points[i].y, b.points[i].y) << i;
    EXPECT_EQ(a.points[i].z, b.points[i].z) << i;
    EXPECT_EQ(a.points[i].intensity, b.points[i].intensity) << i;
  }
}

}  // namespace

TEST(ScanIo, EveryPointFormatRoundTripsExactly) {
  Scratch dir;
  for (bool intensity : {true, false})
    for (const char* name : {"a.bin", "a.pcd", "a.ply", "a.npy"})
      for (bool binary : {true, false}) {
        const PointCloud c = sample_cloud(intensity);
        const std::string path = dir / name;
        write_scan(path, c, WriteOptions{binary});
        PointCloud back = read_scan(path);
        if (std::string(name) == "a.bin") {  // .bin always carries intensity (0 when absent)
          EXPECT_TRUE(back.has_intensity);
          back.has_intensity = intensity;
        }
        expect_same(c, back);
      }
  EXPECT_EQ(dir.count(), 4u);  // no temporaries left behind
}

TEST(ScanIo, WrittenHeadersAreTheStandardOnes) {
  Scratch dir;
  write_scan(dir / "a.pcd", sample_cloud(true, 3), WriteOptions{false});
  EXPECT_EQ(read_file(dir / "a.pcd")
                .rfind("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\n"
                       "TYPE F F F F\nCOUNT 1 1 1 1\nWIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\nDATA ascii\n"
                       "0.123456791 7 -1.70000005 0\n",
                       0),
            0u);
  write_scan(dir / "a.ply", sample_cloud(false, 3));
  const std::string ply = read_file(dir / "a.ply");
  EXPECT_EQ(ply.rfind("ply\nformat binary_little_endian 1.0\n", 0), 0u);
  EXPECT_NE(ply.find("element vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n"),
            std::string::npos);
  EXPECT_EQ(ply.size() - ply.find("end_header\n") - 11, 3u * 12u);
  write_scan(dir / "a.npy", sample_cloud(true, 3));
  EXPECT_EQ(read_npy(dir / "a.npy").shape, (std::vector<size_t>{3, 4}));
}

// Binary files whose records are the points' own memory are written from it:
// the same bytes as the encoders give.
TEST(ScanIo, WrittenFilesAreTheEncodersBytes) {
  Scratch dir;
  for (bool intensity : {true, false}) {
    const PointCloud c = sample_cloud(intensity, 1000);
    for (bool binary : {true, false}) {
      write_scan(dir / "a.ply", c, WriteOptions{binary});
      EXPECT_TRUE(read_file(dir / "a.ply") == encode_ply(c, binary)) << intensity << binary;
    }
    for (const std::string fields : {"", "xyz", "xyzi", "ixyz"}) {
      WriteOptions w;
      w.bin_fields = fields;
      write_scan(dir / "a.bin", c, w);
      EXPECT_TRUE(read_file(dir / "a.bin") == encode_bin(c, dir / "a.bin", bin_layout(dir / "a.bin", fields)))
          << intensity << " " << fields;
    }
    write_scan(dir / "a.npy", c);
    const NpyArray back = read_npy(dir / "a.npy");
    ASSERT_EQ(back.shape, (std::vector<size_t>{c.size(), intensity ? 4u : 3u}));
    std::vector<float> want;
    for (const Point& q : c.points) {
      want.insert(want.end(), {q.x, q.y, q.z});
      if (intensity) want.push_back(q.intensity);
    }
    EXPECT_TRUE(read_file(dir / "a.npy") == encode_npy(want.data(), back.shape)) << intensity;
  }
  EXPECT_EQ(dir.count(), 3u);  // no temporaries left behind
}

TEST(ScanIo, ReadsForeignPlyLayouts) {
  Scratch dir;
  // CloudCompare-style: double xyz, scalar_Intensity, and a face element.
  std::string b =
      "ply\nformat binary_little_endian 1.0\ncomment CloudCompare\nelement vertex 2\nproperty double x\n"
      "property double y\nproperty double z\nproperty uchar red\nproperty float scalar_Intensity\n"
      "element face 1\nproperty list uchar int vertex_indices\nend_header\n";
  for (int i = 0; i < 2; ++i) {
    const double xyz[3] = {0.5 * i, 1.0, -3.0};
    const uint8_t red = 9;
    const float in = 0.25f * i;
    b.append(reinterpret_cast<const char*>(xyz), 24);
    b.append(reinterpret_cast<const char*>(&red), 1);
    b.append(reinterpret_cast<const char*>(&in), 4);
  }
  b += std::string("\x03\0\0\0\0\1\0\0\0\1\0\0\0", 13);
  write_bytes(dir / "cc.ply", b);
  const PointCloud c = read_scan(dir / "cc.ply");
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(c.points[1].x, 0.5f);
  EXPECT_EQ(c.points[1].intensity, 0.25f);

  write_bytes(dir / "a.ply", "ply\r\nformat ascii 1.0\r\nelement vertex 1\r\nproperty float x\r\nproperty float y\r\n"
                             "property float z\r\nend_header\r\n1 2 3\r\n");
  EXPECT_EQ(read_scan(dir / "a.ply").points[0].y, 2.f);
}

TEST(ScanIo, RangeImagesInEveryNpyLayout) {
  Scratch dir;
  // H x W (W not 3 or 4: those are N x 3 / N x 4 point arrays), H x W x 2, B x C x H x W.
  std::vector<float> hw(10), hw2(20), bchw(40, 99.f);  // bchw: 2 x 2 x 2 x 5, second batch ignored
  for (int i = 0; i < 10; ++i) {
    hw[i] = hw2[2 * i] = bchw[i] = float(i + 1);
    hw2[2 * i + 1] = bchw[10 + i] = float(10 * (i + 1));
  }
  write_npy(dir / "hw.npy", hw.data(), {2, 5});
  write_npy(dir / "hw2.npy", hw2.data(), {2, 5, 2});
  write_npy(dir / "bchw.npy", bchw.data(), {2, 2, 2, 5});
  for (const char* f : {"hw.npy", "hw2.npy", "bchw.npy"}) {
    EXPECT_TRUE(is_range_image_file(dir / f));
    const RangeImage img = read_range_image(dir / f);
    ASSERT_EQ(img.rows, 2);
    ASSERT_EQ(img.cols, 5);
    EXPECT_EQ(img.at(1, 2), 8.f) << f;
    EXPECT_EQ(img.intensity[7], std::string(f) == "hw.npy" ? 0.f : 80.f) << f;
  }
  EXPECT_EQ(read_range_image(dir / "hw.npy", true, 80.f).at(0, 1), 160.f);
  // The reference's fixture files: float32 C order and Fortran order.
  EXPECT_EQ(read_range_image(kDir + "carla_32x2048_loaded.npy").cols, 2048);
  EXPECT_EQ(read_range_image(kDir + "kitti_scan_range_intensity_64x1024x2.npy").rows, 64);
  write_scan(dir / "pts.npy", sample_cloud(true, 5));
  EXPECT_FALSE(is_range_image_file(dir / "pts.npy"));

  RangeImage img(4, 5);
  for (size_t i = 0; i < img.size(); ++i) img.range[i] = float(i) * 0.5f, img.intensity[i] = float(i);
  write_range_image(dir / "img.npy", img);
  EXPECT_EQ(read_npy(dir / "img.npy").shape, (std::vector<size_t>{4, 5, 2}));
  const RangeImage back = read_range_image(dir / "img.npy");
  EXPECT_EQ(back.range, img.range);
  EXPECT_EQ(back.intensity, img.intensity);
}

TEST(ScanIo, CarlaRimgLoadsExactlyAsTheReference) {
  const RangeImage img = read_range_image(kDir + "carla_32x2048.rimg");
  const NpyArray ref = read_npy(kDir + "carla_32x2048_loaded.npy");  // Fortran order in the file
  ASSERT_EQ(img.rows, 32);
  ASSERT_EQ(img.cols, 2048);
  ASSERT_EQ(ref.size(), img.size());
  for (size_t i = 0; i < img.size(); ++i) ASSERT_EQ(img.range[i], ref.data[i]) << i;
  // Writing it back reproduces the file byte for byte.
  Scratch dir;
  write_range_image(dir / "c.rimg", img);
  EXPECT_TRUE(read_file(dir / "c.rimg") == read_file(kDir + "carla_32x2048.rimg"));
}

TEST(ScanIo, HalfPrecisionConversionRoundsToNearestEven) {
  for (uint32_t h = 0; h < 0x10000; ++h) {
    const float f = half_to_float(uint16_t(h));
    if (std::isnan(f)) continue;
    ASSERT_EQ(float_to_half(f), h) << h;
  }
  EXPECT_EQ(half_to_float(float_to_half(1.f + 1.f / 2048.f)), 1.f);  // tie -> even
  EXPECT_EQ(half_to_float(float_to_half(70000.f)), INFINITY);
}

// ---- bad input: the message names the file, nothing is written ----

TEST(ScanIoErrors, Bin) {
  Scratch dir;
  write_bytes(dir / "t.bin", std::string(17, '\0'));
  expect_error([&] { read_scan(dir / "t.bin"); }, dir / "t.bin", "not a multiple of 16");
  write_bytes(dir / "e.bin", "");
  expect_error([&] { read_scan(dir / "e.bin"); }, dir / "e.bin", "empty point cloud");
  expect_error([&] { read_scan(dir / "missing.bin"); }, dir / "missing.bin", "cannot open");
}

TEST(ScanIoErrors, Ply) {
  Scratch dir;
  const std::string head = "ply\nformat binary_little_endian 1.0\nelement vertex 2\n";
  const std::string xyz = "property float x\nproperty float y\nproperty float z\nend_header\n";
  const struct {
    std::string body, what;
  } cases[] = {
      {"plx\n", "bad magic"},
      {"ply\nformat binary_big_endian 1.0\n", "binary_big_endian is not supported"},
      {"ply\nformat ascii 2.0\n", "unsupported PLY version"},
      {"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n", "no end_header"},
      {head + xyz + std::string(23, '\0'), "truncated PLY data"},
      {head + xyz + std::string(25, '\0'), "oversized PLY file"},
      {head + "property float x\nproperty float y\nproperty list uchar int z\nend_header\n", "list properties"},
      {head + "property float x\nproperty float y\nend_header\n", "lacks x, y and z"},
      {head + "property int x\nproperty float y\nproperty float z\nend_header\n", "must be float or double"},
      {head + "property half x\n", "unsupported PLY property type 'half'"},
      {"ply\nformat ascii 1.0\nelement vertex 0\n" + xyz, "empty point cloud"},
      {"ply\nformat ascii 1.0\nelement face 3\nend_header\n", "no vertex element"},
      {"ply\nformat ascii 1.0\nelement vertex 2\n" + xyz + "1 2 3\n4 5\n", "truncated data"},
      {"ply\nelement vertex 1\n" + xyz, "no format line"},
      // Counts far beyond the bytes present (a fuzzer's find: the ascii reader allocated them first).
      {"ply\nformat ascii 1.0\nelement vertex 4444444444444444443\n" + xyz + "2 0.5 0\n", "header claims"},
      {"ply\nformat binary_little_endian 1.0\nelement vertex 4444444444444444443\n" + xyz + std::string(24, '\0'),
       "header claims"},
  };
  for (const auto& c : cases) {
    write_bytes(dir / "bad.ply", c.body);
    expect_error([&] { read_scan(dir / "bad.ply"); }, dir / "bad.ply", c.what);
  }
}

TEST(ScanIoErrors, NpyAndRimg) {
  Scratch dir;
  write_bytes(dir / "m.npy", "\x93NUMPX garbage");
  expect_error([&] { read_scan(dir / "m.npy"); }, dir / "m.npy", "bad magic");
  const std::vector<float> v(10, 1.f);
  write_npy(dir / "five.npy", v.data(), {2, 5});
  expect_error([&] { read_scan(dir / "five.npy"); }, dir / "five.npy", "not a point array");
  write_npy(dir / "pts.npy", v.data(), {2, 5});
  write_npy(dir / "pts.npy", v.data(), {0, 3});
  expect_error([&] { read_scan(dir / "pts.npy"); }, dir / "pts.npy", "empty point cloud");
  write_npy(dir / "p3.npy", v.data(), {5, 2, 1});
  expect_error([&] { read_range_image(dir / "p3.npy"); }, dir / "p3.npy", "not a range image");
  std::string good = encode_npy(v.data(), {2, 5});
  write_bytes(dir / "t.npy", good.substr(0, good.size() - 3));
  expect_error([&] { read_range_image(dir / "t.npy"); }, dir / "t.npy", "truncated .npy data");
  write_bytes(dir / "o.npy", good + "x");
  expect_error([&] { read_range_image(dir / "o.npy"); }, dir / "o.npy", "oversized .npy file");
  std::string c8 = good;
  c8.replace(c8.find("<f4"), 3, "<c8");
  write_bytes(dir / "c.npy", c8);
  expect_error([&] { read_range_image(dir / "c.npy"); }, dir / "c.npy", "unsupported npy dtype '<c8'");

  const std::string rimg = read_file(kDir + "carla_32x2048.rimg");
  write_bytes(dir / "t.rimg", rimg.substr(0, rimg.size() - 1));
  expect_error([&] { read_range_image(dir / "t.rimg"); }, dir / "t.rimg", "truncated .rimg data");
  write_bytes(dir / "o.rimg", rimg + "xx");
  expect_error([&] { read_range_image(dir / "o.rimg"); }, dir / "o.rimg", "oversized .rimg file");
  write_bytes(dir / "h.rimg", std::string(10, '\0'));
  expect_error([&] { read_range_image(dir / "h.rimg"); }, dir / "h.rimg", "truncated .rimg header");
  write_bytes(dir / "z.rimg", std::string(16, '\0'));
  expect_error([&] { read_range_image(dir / "z.rimg"); }, dir / "z.rimg", "bad size 0 x 0");
  expect_error([&] { read_scan(dir / "z.rimg"); }, dir / "z.rimg", "is a range image");
}

TEST(ScanIoErrors, WritersLeaveNothingBehind) {
  Scratch dir;
  expect_error([&] { write_scan(dir / "e.pcd", PointCloud{}); }, dir / "e.pcd", "empty point cloud");
  expect_error([&] { write_range_image(dir / "e.npy", RangeImage{}); }, dir / "e.npy", "empty");
  EXPECT_EQ(dir.count(), 0u);
  const std::string nowhere = dir / "no/such/dir/a.ply";
  expect_error([&] { write_scan(nowhere, sample_cloud(true)); }, nowhere, "cannot open for writing");
  expect_error<UsageError>([&] { write_scan(dir / "a.xyz", sample_cloud(true)); }, dir / "a.xyz",
                           "unknown scan format");
  expect_error<UsageError>([&] { read_scan(dir / "a.las"); }, dir / "a.las", "unknown scan format");
  EXPECT_EQ(dir.count(), 0u);
}
