// PCD v0.7 (PCL's format), ascii and binary. Extra fields (ring, time, rgb..)
// are skipped; x y z must be float, intensity may be any scalar type.
#include <cstdio>
#include <cstring>
#include <sstream>
#include <vector>

#include "lidar/scan_formats.h"
#include "util/error.h"

namespace tulip {

namespace {

struct PcdField {
  std::string name;
  int size = 4;
  char type = 'F';
  int count = 1;
  size_t offset = 0;  // byte offset inside a binary record
  size_t token = 0;   // token index inside an ascii record
};

std::vector<std::string> words(const std::string& line) {
  std::istringstream ss(line);
  std::vector<std::string> w;
  for (std::string t; ss >> t;) w.push_back(t);
  return w;
}

long long positive_int(const std::string& s, const std::string& path, const std::string& key, bool allow_zero = false) {
  try {
    size_t used = 0;
    const long long v = std::stoll(s, &used);
    if (used == s.size() && (v > 0 || (allow_zero && v == 0))) return v;
  } catch (const std::exception&) {
  }
  throw file_error(path, "PCD header field " + key + " has a bad value '" + s + "'");
}

}  // namespace

PointCloud parse_pcd(const std::string& b, const std::string& path) {
  std::vector<PcdField> fields;
  bool has_version = false, has_size = false, has_type = false;
  long long width = -1, height = -1, points = -1;
  std::string data;
  size_t pos = 0;
  while (data.empty()) {
    std::string line;
    if (!next_line(b, pos, line)) throw file_error(path, "truncated PCD header (no DATA line)");
    const auto w = words(line);
    if (w.empty() || w[0][0] == '#') continue;
    const std::string& key = w[0];
    const size_t n = w.size() - 1;
    if (key == "VERSION") {
      if (n != 1 || (w[1] != "0.7" && w[1] != ".7"))
        throw file_error(path, "unsupported PCD VERSION '" + (n ? w[1] : "") + "' (need 0.7)");
      has_version = true;
    } else if (key == "FIELDS") {
      if (n == 0) throw file_error(path, "PCD header field FIELDS is empty");
      fields.resize(n);
      for (size_t i = 0; i < n; ++i) fields[i].name = w[i + 1];
    } else if (key == "SIZE" || key == "TYPE" || key == "COUNT") {
      if (fields.empty()) throw file_error(path, "PCD header field " + key + " comes before FIELDS");
      if (n != fields.size())
        throw file_error(path, "PCD header field " + key + " has " + std::to_string(n) + " entries for " +
                                   std::to_string(fields.size()) + " FIELDS");
      for (size_t i = 0; i < n; ++i) {
        if (key == "SIZE") {
          const long long s = positive_int(w[i + 1], path, key);
          if (s != 1 && s != 2 && s != 4 && s != 8) throw file_error(path, "PCD SIZE " + w[i + 1] + " is not 1, 2, 4 or 8");
          fields[i].size = int(s);
        } else if (key == "TYPE") {
          if (w[i + 1] != "F" && w[i + 1] != "I" && w[i + 1] != "U")
            throw file_error(path, "PCD TYPE '" + w[i + 1] + "' is not F, I or U");
          fields[i].type = w[i + 1][0];
        } else {
          fields[i].count = int(positive_int(w[i + 1], path, key));
        }
      }
      if (key == "SIZE") has_size = true;
      if (key == "TYPE") has_type = true;
    } else if (key == "WIDTH" || key == "HEIGHT" || key == "POINTS") {
      if (n != 1) throw file_error(path, "PCD header field " + key + " needs one value");
      const long long v = positive_int(w[1], path, key, true);
      (key == "WIDTH" ? width : key == "HEIGHT" ? height : points) = v;
    } else if (key == "VIEWPOINT") {
      if (n != 7) throw file_error(path, "PCD header field VIEWPOINT needs 7 values");
    } else if (key == "DATA") {
      if (n != 1) throw file_error(path, "PCD header field DATA needs one value");
      data = w[1];
      if (data == "binary_compressed")
        throw file_error(path, "PCD DATA binary_compressed is not supported (use ascii or binary)");
      if (data != "ascii" && data != "binary") throw file_error(path, "PCD DATA '" + data + "' is not ascii or binary");
    } else {
      throw file_error(path, "unknown PCD header field '" + key + "'");
    }
  }
  if (!has_version) throw file_error(path, "PCD header has no VERSION");
  if (fields.empty()) throw file_error(path, "PCD header has no FIELDS");
  if (!has_size || !has_type) throw file_error(path, std::string("PCD header has no ") + (has_size ? "TYPE" : "SIZE"));
  if (width < 0 || height < 0) throw file_error(path, std::string("PCD header has no ") + (width < 0 ? "WIDTH" : "HEIGHT"));
  if (points < 0) points = width * height;
  if (points != width * height)
    throw file_error(path, "PCD POINTS " + std::to_string(points) + " != WIDTH*HEIGHT " + std::to_string(width * height));
  if (points == 0) throw file_error(path, "empty point cloud (POINTS 0)");

  int ix = -1, iy = -1, iz = -1, ii = -1;
  size_t record = 0, tokens = 0;
  for (size_t i = 0; i < fields.size(); ++i) {
    PcdField& f = fields[i];
    if (f.type == 'F' && f.size != 4 && f.size != 8)
      throw file_error(path, "PCD field '" + f.name + "' is TYPE F with SIZE " + std::to_string(f.size));
    f.offset = record;
    f.token = tokens;
    record += size_t(f.size) * f.count;
    tokens += f.count;
    int* slot = f.name == "x" ? &ix : f.name == "y" ? &iy : f.name == "z" ? &iz : f.name == "intensity" ? &ii : nullptr;
    if (!slot) continue;
    if (*slot >= 0) throw file_error(path, "PCD field '" + f.name + "' appears twice");
    if (f.count != 1) throw file_error(path, "PCD field '" + f.name + "' has COUNT " + std::to_string(f.count) + " (need 1)");
    if (f.name != "intensity" && f.type != 'F')
      throw file_error(path, "PCD field '" + f.name + "' must be TYPE F (float), not " + std::string(1, f.type));
    *slot = int(i);
  }
  if (ix < 0 || iy < 0 || iz < 0) throw file_error(path, "PCD FIELDS lack x, y and z");

  PointCloud cloud;
  cloud.has_intensity = ii >= 0;
  cloud.points.resize(size_t(points));
  if (data == "binary") {
    const size_t need = record * size_t(points), have = b.size() - std::min(pos, b.size());
    if (have < need)
      throw file_error(path, "truncated PCD data: expected " + std::to_string(need) + " bytes, found " + std::to_string(have));
    if (have > need)
      throw file_error(path, "oversized PCD file: " + std::to_string(have - need) + " bytes after POINTS records");
    const char* base = b.data() + pos;
    auto get = [&](size_t k, int f) {
      return read_scalar(base + k * record + fields[f].offset, fields[f].type, fields[f].size);
    };
    for (size_t k = 0; k < size_t(points); ++k)
      cloud.points[k] = make_point([&](int f) { return get(k, f); }, ix, iy, iz, ii);
  } else {
    std::vector<double> rec(tokens);
    for (size_t k = 0; k < size_t(points); ++k) {
      for (size_t t = 0; t < tokens; ++t) rec[t] = parse_number(b, pos, path, "PCD point " + std::to_string(k));
      cloud.points[k] = make_point([&](int f) { return rec[fields[f].token]; }, ix, iy, iz, ii);
    }
    if (b.find_first_not_of(" \t\r\n", std::min(pos, b.size())) != std::string::npos)
      throw file_error(path, "oversized PCD file: data after POINTS " + std::to_string(points) + " records");
  }
  return cloud;
}

std::string encode_pcd(const PointCloud& c, bool binary) {
  const bool in = c.has_intensity;
  const size_t n = c.size();
  std::string s = "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n";
  s += in ? "FIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
          : "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n";
  s += "WIDTH " + std::to_string(n) + "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " + std::to_string(n) + "\n";
  s += binary ? "DATA binary\n" : "DATA ascii\n";
  append_points(s, c, binary);
  return s;
}

}  // namespace tulip
