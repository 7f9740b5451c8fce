// PCD files: every DATA kind and field layout built here, the LZF codec,
// round trips, PCL reading what we write, and malformed files.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>

#include "lidar/formats/lzf.h"
#include "lidar/scan_io.h"
#include "tests/lidar/lidar_test_util.h"

using namespace tulip;
using tulip::testing::expect_error;
using tulip::testing::Scratch;
using tulip::testing::write_bytes;

namespace {

// One field of a hand-built PCD file.
struct Field {
  std::string name;
  char type = 'F';
  int size = 4;
  int count = 1;
};

// Little-endian bytes of `v` as a PCD scalar.
std::string scalar(double v, char type, int size) {
  char b[8];
  if (type == 'F' && size == 4) {
    const float f = float(v);
    std::memcpy(b, &f, 4);
  } else if (type == 'F')
    std::memcpy(b, &v, 8);
  else if (type == 'I') {
    const int64_t i = int64_t(v);
    std::memcpy(b, &i, 8);
  } else {
    const uint64_t u = uint64_t(v);
    std::memcpy(b, &u, 8);
  }
  return std::string(b, size_t(size));  // little-endian: the low bytes come first
}

std::string header(const std::vector<Field>& fs, size_t width, size_t height, const std::string& data) {
  std::string names, size, type, count;
  for (const Field& f : fs) {
    names += " " + f.name;
    size += " " + std::to_string(f.size);
    type += std::string(" ") + f.type;
    count += " " + std::to_string(f.count);
  }
  return "# .PCD v0.7\nVERSION 0.7\nFIELDS" + names + "\nSIZE" + size + "\nTYPE" + type + "\nCOUNT" + count +
         "\nWIDTH " + std::to_string(width) + "\nHEIGHT " + std::to_string(height) +
         "\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " + std::to_string(width * height) + "\nDATA " + data + "\n";
}

// A whole file: rows[k][f] is field f of point k (repeated COUNT times).
std::string build_pcd(const std::vector<Field>& fs, const std::vector<std::vector<double>>& rows,
                      const std::string& data, size_t height = 1) {
  std::string s = header(fs, rows.size() / height, height, data);
  if (data == "ascii") {
    char buf[64];
    for (const auto& r : rows) {
      for (size_t f = 0; f < fs.size(); ++f)
        for (int c = 0; c < fs[f].count; ++c) {
          std::snprintf(buf, sizeof buf, fs[f].type == 'F' ? "%.17g " : "%.0f ", r[f]);
          s += buf;
        }
      s += "\n";
    }
    return s;
  }
  std::string body;
  if (data == "binary") {
    for (const auto& r : rows)
      for (size_t f = 0; f < fs.size(); ++f)
        for (int c = 0; c < fs[f].count; ++c) body += scalar(r[f], fs[f].type, fs[f].size);
    return s + body;
  }
  for (size_t f = 0; f < fs.size(); ++f)  // binary_compressed: field-major
    for (const auto& r : rows)
      for (int c = 0; c < fs[f].count; ++c) body += scalar(r[f], fs[f].type, fs[f].size);
  const std::string z = lzf_compress(body.data(), body.size());
  const uint32_t sizes[2] = {uint32_t(z.size()), uint32_t(body.size())};
  return s + std::string(reinterpret_cast<const char*>(sizes), 8) + z;
}

// The sizes and LZF stream of a binary_compressed file, spliced by hand.
std::string compressed_file(const std::string& head, uint32_t packed, uint32_t raw,
                            const std::string& stream) {
  const uint32_t sizes[2] = {packed, raw};
  return head + std::string(reinterpret_cast<const char*>(sizes), 8) + stream;
}

const char* kKinds[] = {"ascii", "binary", "binary_compressed"};

PointCloud sample_cloud(size_t n, bool ring, bool time) {
  PointCloud c;
  for (size_t i = 0; i < n; ++i) {
    const float t = float(i);
    c.points.push_back({std::sin(t) * 10.f + 0.123456789f, std::cos(t) * 7.f - 1e-7f * t, t * 0.001f - 1.7f,
                        float(i % 100) / 99.f});
    if (ring) c.ring.push_back(int(i % 64) * 1000 % 65536);
    if (time) c.time.push_back(1e-6f * t + 1e-9f);
  }
  return c;
}

void expect_same(const PointCloud& a, const PointCloud& b) {
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(a.has_intensity, b.has_intensity);
  EXPECT_EQ(a.ring, b.ring);
  EXPECT_EQ(a.time, b.time);
  for (size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a.points[i].x, b.points[i].x) << i;
    ASSERT_EQ(a.points[i].y, b.points[i].y) << i;
    ASSERT_EQ(a.points[i].z, b.points[i].z) << i;
    ASSERT_EQ(a.points[i].intensity, b.points[i].intensity) << i;
  }
}

}  // namespace

// ---- LZF ----

TEST(Lzf, RoundTripsVariedData) {
  std::mt19937 rng(7);
  std::vector<std::string> inputs = {"", "a", "ab", "abc", "aaaa", std::string(100000, '\0')};
  std::string random(50000, '\0'), pattern, far, floats;
  for (char& c : random) c = char(rng());
  for (int i = 0; i < 20000; ++i) pattern += "xyz" + std::to_string(i % 37);
  // Repeats just inside and just outside the 8192-byte window.
  const std::string chunk = random.substr(0, 300);
  far = chunk + random.substr(300, 8192 - 300) + chunk + random.substr(9000, 8193) + chunk;
  for (int i = 0; i < 30000; ++i) {
    const float v = std::round(std::sin(i * 0.01f) * 1000.f) / 100.f;
    floats.append(reinterpret_cast<const char*>(&v), 4);
  }
  inputs.insert(inputs.end(), {random, pattern, far, floats, std::string(264, 'r'), std::string(265, 'r')});
  for (size_t t = 0; t < inputs.size(); ++t) {
    const std::string& in = inputs[t];
    const std::string z = lzf_compress(in.data(), in.size());
    EXPECT_LE(z.size(), in.size() + in.size() / 32 + 1) << t;
    std::string out(in.size(), '\0');
    const LzfResult r = lzf_decompress(z.data(), z.size(), &out[0], out.size());
    ASSERT_EQ(r.error, nullptr) << t << ": " << r.error;
    ASSERT_EQ(r.produced, in.size()) << t;
    EXPECT_TRUE(out == in) << t;
  }
  EXPECT_LT(lzf_compress(inputs[5].data(), inputs[5].size()).size(), 1200u);  // runs compress
}

TEST(Lzf, DecodesTheLiblzfFormat) {
  // A literal "abc", a 3-byte back-reference 3 back, then a long (7 + 1 + 2
  // bytes) reference one back: a run of the last byte.
  const std::string z = std::string(
                            "\x02"
                            "abc") +
                        "\x20\x02" + std::string("\xe0\x01\x00", 3);
  char out[16];
  const LzfResult r = lzf_decompress(z.data(), z.size(), out, sizeof out);
  ASSERT_EQ(r.error, nullptr);
  EXPECT_EQ(std::string(out, r.produced), "abcabccccccccccc");
}

TEST(Lzf, RejectsBadStreamsWithoutOverrunning) {
  char out[8];
  const struct {
    std::string stream;
    const char* what;
  } cases[] = {
      {std::string("\x20\x00", 2), "before the start"},  // reference into nothing
      {std::string("\x00"
                   "a\x20\x01",
                   4),
       "before the start"},  // 2 back with 1 byte out
      {"\x05"
       "abc",
       "past the end of the stream"},  // literal cut off
      {std::string("\x00"
                   "a\x20",
                   3),
       "cut off"},  // reference lacks its offset
      {std::string("\x00"
                   "a\xe0",
                   3),
       "cut off"},  // long reference lacks its length
      {"\x09"
       "0123456789",
       "more than the declared size"},  // literal too long
      {std::string("\x00"
                   "a\xe0\x10\x00",
                   5),
       "more than the declared size"},
  };
  for (const auto& c : cases) {
    const LzfResult r = lzf_decompress(c.stream.data(), c.stream.size(), out, sizeof out);
    ASSERT_NE(r.error, nullptr) << c.what;
    EXPECT_NE(std::string(r.error).find(c.what), std::string::npos) << r.error;
    EXPECT_LE(r.produced, sizeof out);
  }
}

// ---- reading ----

TEST(PcdRead, EveryDataKindTypeSizeAndCount) {
  Scratch dir;
  const std::vector<Field> intensity_types = {
      {"intensity", 'U', 1}, {"intensity", 'U', 2}, {"intensity", 'I', 2}, {"intensity", 'I', 4},
      {"intensity", 'U', 4}, {"intensity", 'F', 4}, {"intensity", 'F', 8}, {"intensity", 'I', 8},
      {"intensity", 'U', 8}, {"intensity", 'I', 1}};
  const std::vector<Field> ring_types = {{"ring", 'U', 1}, {"ring", 'U', 2}, {"ring", 'U', 4},
                                         {"ring", 'U', 8}, {"ring", 'I', 1}, {"ring", 'I', 2},
                                         {"ring", 'I', 4}, {"ring", 'I', 8}};
  const Field skipped[] = {{"rgb", 'U', 4, 1}, {"normal", 'F', 8, 3}, {"_", 'U', 1, 5}, {"label", 'I', 2, 2}};
  int files = 0;
  for (const char* kind : kKinds)
    for (size_t it = 0; it < intensity_types.size(); ++it)
      for (int order = 0; order < 4; ++order) {
        const int xyz_size = (it + order) % 2 ? 8 : 4;
        const Field& ring = ring_types[(it + order) % ring_types.size()];
        // Four field orders: the channels interleaved with a skipped field.
        std::vector<Field> fs = {
            {"x", 'F', xyz_size}, {"y", 'F', xyz_size}, {"z", 'F', xyz_size}, intensity_types[it], ring,
            skipped[order]};
        std::vector<int> perm = order == 0   ? std::vector<int>{0, 1, 2, 3, 4, 5}
                                : order == 1 ? std::vector<int>{5, 4, 3, 2, 1, 0}
                                : order == 2 ? std::vector<int>{3, 0, 5, 1, 4, 2}
                                             : std::vector<int>{1, 5, 2, 4, 0, 3};
        std::vector<Field> pf;
        for (int p : perm) pf.push_back(fs[size_t(p)]);
        std::vector<std::vector<double>> rows;
        for (int k = 0; k < 7; ++k) {
          const std::vector<double> v = {1.5 + k, -2.25 * k, 0.125, double(k * 17 % 100), double(k % 5 + 60),
                                         9.0};
          std::vector<double> r;
          for (int p : perm) r.push_back(v[size_t(p)]);
          rows.push_back(r);
        }
        const std::string path = dir / ("f" + std::to_string(files++) + ".pcd");
        write_bytes(path, build_pcd(pf, rows, kind));
        const PointCloud c = read_scan(path);
        ASSERT_EQ(c.size(), 7u) << path;
        ASSERT_TRUE(c.has_intensity);
        ASSERT_EQ(c.ring.size(), 7u) << path;
        EXPECT_FALSE(c.has_time());
        for (int k = 0; k < 7; ++k) {
          ASSERT_EQ(c.points[k].x, 1.5f + k) << path;
          ASSERT_EQ(c.points[k].y, -2.25f * k) << path;
          ASSERT_EQ(c.points[k].z, 0.125f) << path;
          ASSERT_EQ(c.points[k].intensity, float(k * 17 % 100)) << path << " " << kind;
          ASSERT_EQ(c.ring[k], k % 5 + 60) << path << " " << kind;
        }
      }
  EXPECT_EQ(files, 120);
}

TEST(PcdRead, OrganizedCloudDropsNonFinitePointsKeepingChannelsAligned) {
  Scratch dir;
  const std::vector<Field> fs = {
      {"x"}, {"y"}, {"z"}, {"ring", 'U', 2}, {"time", 'F', 4}, {"intensity", 'U', 1}};
  std::vector<std::vector<double>> rows;
  for (int k = 0; k < 12; ++k) {  // 3 rows x 4 columns; every third point has no return
    double x = k, y = 1, z = 2;
    if (k % 3 == 1) {
      const int which = k / 3 % 3;
      (which == 0 ? x : which == 1 ? y : z) = k % 2 ? NAN : -INFINITY;
    }
    rows.push_back({x, y, z, double(k / 4), 0.01 * k, double(k)});
  }
  for (const char* kind : kKinds) {
    const std::string path = dir / (std::string(kind) + ".pcd");
    write_bytes(path, build_pcd(fs, rows, kind, 3));
    const PointCloud c = read_scan(path);
    ASSERT_EQ(c.size(), 8u) << kind;
    ASSERT_EQ(c.ring.size(), 8u);
    ASSERT_EQ(c.time.size(), 8u);
    size_t i = 0;
    for (int k = 0; k < 12; ++k) {
      if (k % 3 == 1) continue;
      EXPECT_EQ(c.points[i].x, float(k)) << kind;
      EXPECT_EQ(c.points[i].intensity, float(k)) << kind;
      EXPECT_EQ(c.ring[i], k / 4) << kind;
      EXPECT_EQ(c.time[i], float(0.01 * k)) << kind;
      ++i;
    }
  }
}

TEST(PcdRead, TimeFieldsBecomeSeconds) {
  Scratch dir;
  std::vector<std::vector<double>> rows;
  for (int k = 0; k < 4; ++k) rows.push_back({double(k), 0, 0, 0});
  // Float seconds are kept as they are.
  rows[1][3] = -0.05;
  write_bytes(dir / "time.pcd", build_pcd({{"x"}, {"y"}, {"z"}, {"time", 'F', 4}}, rows, "binary"));
  EXPECT_EQ(read_scan(dir / "time.pcd").time, (std::vector<float>{0, -0.05f, 0, 0}));
  // Ouster's `t`: uint32 nanoseconds since the start of the scan.
  for (int k = 0; k < 4; ++k) rows[k][3] = 25000000.0 * k;
  write_bytes(dir / "t.pcd", build_pcd({{"x"}, {"y"}, {"z"}, {"t", 'U', 4}}, rows, "binary_compressed"));
  EXPECT_EQ(read_scan(dir / "t.pcd").time, (std::vector<float>{0, 0.025f, 0.05f, 0.075f}));
  // Hesai's `timestamp`: double epoch seconds, kept as offsets from the earliest.
  for (int k = 0; k < 4; ++k) rows[k][3] = 1592881234.5 + 0.03125 * (3 - k);
  write_bytes(dir / "ts.pcd", build_pcd({{"x"}, {"y"}, {"z"}, {"timestamp", 'F', 8}}, rows, "ascii"));
  EXPECT_EQ(read_scan(dir / "ts.pcd").time, (std::vector<float>{0.09375f, 0.0625f, 0.03125f, 0}));
  // A time field with COUNT > 1 is not a per-point time: skipped.
  write_bytes(dir / "c2.pcd", build_pcd({{"x"}, {"y"}, {"z"}, {"t", 'U', 4, 2}}, rows, "binary"));
  EXPECT_FALSE(read_scan(dir / "c2.pcd").has_time());
}

TEST(PcdRead, XyzOnlyAndCrlfAscii) {
  Scratch dir;
  write_bytes(dir / "a.pcd", header({{"x"}, {"y"}, {"z"}, {"rgb", 'U', 4}}, 2, 1, "ascii") +
                                 "1 2 3 4278190080\r\n-0.5 1e-3 7 0\r\n");
  const PointCloud c = read_scan(dir / "a.pcd");
  ASSERT_EQ(c.size(), 2u);
  EXPECT_FALSE(c.has_intensity);
  EXPECT_FALSE(c.has_ring());
  EXPECT_EQ(c.points[1].y, 1e-3f);
}

// ---- writing ----

TEST(PcdWrite, RoundTripsKeepPointsIntensityRingAndTimeExactly) {
  Scratch dir;
  for (bool ring : {false, true})
    for (bool time : {false, true})
      for (bool intensity : {false, true})
        for (int kind = 0; kind < 3; ++kind) {
          PointCloud c = sample_cloud(1000, ring, time);
          c.has_intensity = intensity;
          if (!intensity)
            for (Point& p : c.points) p.intensity = 0;
          WriteOptions wo;
          wo.binary = kind != 0;
          wo.compress = kind == 2;
          write_scan(dir / "r.pcd", c, wo);
          expect_same(c, read_scan(dir / "r.pcd"));
        }
  write_scan(dir / "h.pcd", sample_cloud(3, true, true), WriteOptions{false});
  EXPECT_EQ(read_file(dir / "h.pcd")
                .rfind("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
                       "FIELDS x y z intensity ring time\nSIZE 4 4 4 4 2 4\nTYPE F F F F U F\n"
                       "COUNT 1 1 1 1 1 1\nWIDTH 3\n",
                       0),
            0u);
  WriteOptions both;
  both.binary = false;
  both.compress = true;
  expect_error<UsageError>([&] { write_scan(dir / "x.pcd", sample_cloud(3, false, false), both); },
                           dir / "x.pcd", "cannot also be ascii");
  PointCloud wide = sample_cloud(3, true, false);
  wide.ring[1] = 70000;
  expect_error([&] { write_scan(dir / "w.pcd", wide); }, dir / "w.pcd", "ring 70000 of point 1");
  wide.ring.pop_back();
  expect_error([&] { write_scan(dir / "w.pcd", wide); }, dir / "w.pcd", "2 ring values for 3 points");
}

// PCL's own tool must read what we write; `pcl-tools` is in the Makefile's PACKAGES.
TEST(PcdWrite, PclReadsOurFiles) {
  ASSERT_EQ(std::system("command -v pcl_convert_pcd_ascii_binary >/dev/null 2>&1"), 0)
      << "pcl_convert_pcd_ascii_binary is not on PATH: install pcl-tools (make deps does)";
  Scratch dir;
  const PointCloud c = sample_cloud(5000, true, true);
  for (int kind = 0; kind < 3; ++kind) {
    WriteOptions wo;
    wo.binary = kind != 0;
    wo.compress = kind == 2;
    write_scan(dir / "ours.pcd", c, wo);
    const std::string cmd = "pcl_convert_pcd_ascii_binary " + (dir / "ours.pcd") + " " + (dir / "pcl.pcd") +
                            " 0 >" + (dir / "log") + " 2>&1";
    ASSERT_EQ(std::system(cmd.c_str()), 0) << read_file(dir / "log");
    const std::string text = read_file(dir / "pcl.pcd");
    EXPECT_NE(text.find("FIELDS x y z intensity ring time\n"), std::string::npos) << text.substr(0, 300);
    EXPECT_NE(text.find("\nPOINTS 5000\nDATA ascii\n"), std::string::npos) << text.substr(0, 300);
    const PointCloud back = read_scan(dir / "pcl.pcd");  // PCL prints 7-8 digits
    ASSERT_EQ(back.size(), c.size());
    EXPECT_EQ(back.ring, c.ring);
    for (size_t i = 0; i < c.size(); i += 499) {
      EXPECT_NEAR(back.points[i].x, c.points[i].x, 1e-5f) << i;
      EXPECT_NEAR(back.points[i].z, c.points[i].z, 1e-5f) << i;
      EXPECT_NEAR(back.points[i].intensity, c.points[i].intensity, 1e-6f) << i;
      EXPECT_NEAR(back.time[i], c.time[i], 1e-9f) << i;
    }
  }
}

// ---- malformed files: a DataError naming the file ----

TEST(PcdErrors, Header) {
  Scratch dir;
  const std::vector<Field> xyz = {{"x"}, {"y"}, {"z"}};
  const std::string ok4 = "4 4 4", F = "F F F", one = "1 1 1";
  auto head = [](const std::string& fields, const std::string& size, const std::string& type,
                 const std::string& count, const std::string& n, const std::string& data) {
    return "VERSION 0.7\nFIELDS " + fields + "\nSIZE " + size + "\nTYPE " + type + "\nCOUNT " + count +
           "\nWIDTH " + n + "\nHEIGHT 1\nPOINTS " + n + "\nDATA " + data + "\n";
  };
  const struct {
    std::string body, what;
  } cases[] = {
      {"VERSION 0.5\n", "unsupported PCD VERSION"},
      {head("x y intensity", ok4, F, one, "1", "ascii") + "1 2 3\n", "lack x, y and z"},
      {head("x y z", "4 4", F, one, "1", "ascii"), "SIZE has 2 entries for 3 FIELDS"},
      {head("x y z", "4 4 3", F, one, "1", "ascii"), "SIZE 3 is not 1, 2, 4 or 8"},
      {head("x y z", ok4, "F F Q", one, "1", "ascii"), "TYPE 'Q'"},
      {head("x y z", ok4, "F F I", one, "1", "ascii"), "must be TYPE F"},
      {head("x y z", "4 4 2", F, one, "1", "ascii"), "TYPE F with SIZE 2"},
      {head("x y z", ok4, F, "1 1 2", "1", "ascii"), "COUNT 2"},
      {head("x y z x", "4 4 4 4", "F F F F", "1 1 1 1", "1", "ascii"), "'x' appears twice"},
      {head("x y z", ok4, F, one, "x", "ascii"), "WIDTH has a bad value"},
      {head("x y z", ok4, F, one, "0", "ascii"), "empty point cloud"},
      {head("x y z", ok4, F, one, "2", "lzf"), "DATA 'lzf'"},
      {"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n", "no DATA line"},
      {"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 1\nPOINTS 3\nDATA ascii\n",
       "POINTS 3 != WIDTH*HEIGHT 2"},
      {"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 4294967296\nHEIGHT 4294967296\nDATA "
       "binary\n",
       "overflows"},
      {"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nHEIGHT 1\nDATA ascii\n1 2 3\n", "no VERSION"},
      {"VERSION 0.7\nCOLOR red\n", "unknown PCD header field 'COLOR'"},
      {header(xyz, 2, 1, "ascii") + "nan 1 1\n1 inf 1\n", "no finite points"},
  };
  for (const auto& c : cases) {
    write_bytes(dir / "bad.pcd", c.body);
    expect_error([&] { read_scan(dir / "bad.pcd"); }, dir / "bad.pcd", c.what);
  }
}

TEST(PcdErrors, DataSections) {
  Scratch dir;
  const std::vector<Field> xyz = {{"x"}, {"y"}, {"z"}};
  const std::string ring_i = header({{"x"}, {"y"}, {"z"}, {"ring", 'I', 2}}, 1, 1, "binary");
  const struct {
    std::string body, what;
  } cases[] = {
      {header(xyz, 2, 1, "binary") + std::string(23, '\0'), "truncated PCD data"},
      {header(xyz, 2, 1, "binary") + std::string(25, '\0'), "oversized PCD file"},
      {header(xyz, 2, 1, "ascii") + "1 2 3\n4 5\n", "truncated PCD data: POINTS 2 of 3 values cannot fit"},
      {header(xyz, 2, 1, "ascii") + "1 2 3\n4 5    \n", "truncated data: PCD point 1 is missing"},
      {header(xyz, 1, 1, "ascii") + "1 2 3\n4 5 6\n", "oversized PCD file"},
      {header(xyz, 1, 1, "ascii") + "1 2 abc\n", "bad number 'abc'"},
      {ring_i + std::string(12, '\0') + scalar(-1, 'I', 2), "bad ring value -1 at point 0"},
      {header({{"x"}, {"y"}, {"z"}, {"ring", 'U', 4}}, 1, 1, "ascii") + "0 0 0 65536\n",
       "bad ring value 65536"},
  };
  for (const auto& c : cases) {
    write_bytes(dir / "bad.pcd", c.body);
    expect_error([&] { read_scan(dir / "bad.pcd"); }, dir / "bad.pcd", c.what);
  }
}

TEST(PcdErrors, HugePointCountsFailBeforeAllocating) {
  Scratch dir;
  const std::vector<Field> xyz = {{"x"}, {"y"}, {"z"}};
  const size_t trillion = 1000000000000ull;
  const auto start = std::chrono::steady_clock::now();
  write_bytes(dir / "b.pcd", header(xyz, trillion, 1, "binary") + std::string(24, '\0'));
  expect_error(
      [&] { read_scan(dir / "b.pcd"); }, dir / "b.pcd",
      "truncated PCD data: POINTS 1000000000000 x 12-byte records need more than the 24 bytes found");
  write_bytes(dir / "a.pcd", header(xyz, trillion, 1, "ascii") + "1 2 3\n");
  expect_error([&] { read_scan(dir / "a.pcd"); }, dir / "a.pcd",
               "POINTS 1000000000000 of 3 values cannot fit in the 6 bytes");
  write_bytes(dir / "c.pcd", compressed_file(header(xyz, trillion, 1, "binary_compressed"), 2, 4000000000u,
                                             std::string(2, '\0')));
  expect_error([&] { read_scan(dir / "c.pcd"); }, dir / "c.pcd",
               "uncompressed size 4000000000 does not match POINTS");
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(2));
}

TEST(PcdErrors, CompressedSections) {
  Scratch dir;
  const std::vector<Field> xyz = {{"x"}, {"y"}, {"z"}};
  const std::string h2 = header(xyz, 2, 1, "binary_compressed");           // 24 bytes uncompressed
  const std::string good = std::string("\x17", 1) + std::string(24, 'a');  // one 24-byte literal
  const struct {
    std::string body, what;
  } cases[] = {
      {h2 + "\x01\x00\x00", "need 8 for the sizes"},
      {compressed_file(h2, 100, 24, good), "compressed size 100 is larger than the 25 bytes after it"},
      {compressed_file(h2, 25, 36, good), "uncompressed size 36 does not match POINTS 2 x 12-byte records"},
      {compressed_file(h2, 25, 24, good + "junk"), "not all zero padding"},
      {compressed_file(header(xyz, 100, 1, "binary_compressed"), 3, 1200, std::string("\xe0\xff\x00", 3)),
       "cannot come from 3 compressed bytes"},
      {compressed_file(h2, 0, 24, ""), "cannot come from 0 compressed bytes"},
      {compressed_file(h2, 5, 24,
                       std::string("\x00"
                                   "a\x20\x05\x00",
                                   5)),
       "back-reference points before the start"},
      {compressed_file(h2, 26, 24, std::string("\x18", 1) + std::string(25, 'a')),
       "more than the declared size"},
      {compressed_file(h2, 24, 24, std::string("\x16", 1) + std::string(23, 'a')),
       "decompresses to 23 bytes"},
      {compressed_file(h2, 20, 24, good.substr(0, 20)), "past the end of the stream"},
  };
  for (const auto& c : cases) {
    write_bytes(dir / "bad.pcd", c.body);
    expect_error([&] { read_scan(dir / "bad.pcd"); }, dir / "bad.pcd", c.what);
  }
  // Zero padding after the stream is accepted (writers pad; PCL reads such files).
  write_bytes(dir / "pad.pcd", compressed_file(h2, 25, 24, good + std::string(100, '\0')));
  EXPECT_EQ(read_scan(dir / "pad.pcd").size(), 2u);
}
