// Raw .bin scans: headerless little-endian float32 records. The layout is a
// string of field letters (x y z, i = intensity, r = ring, t = time), either
// given by the caller or implied by the name: KITTI "xyzi" for .bin, nuScenes
// "xyzir" for .pcd.bin. A file is never read with a guessed layout.
#include <cctype>
#include <cstring>
#include <vector>

#include "lidar/scan_formats.h"
#include "lidar/scan_io.h"
#include "util/error.h"

namespace tulip {

namespace {

constexpr const char* kLetters = "xyzirt";

bool ends_with(const std::string& s, const std::string& tail) {
  if (s.size() < tail.size()) return false;
  for (size_t i = 0; i < tail.size(); ++i)
    if (std::tolower(static_cast<unsigned char>(s[s.size() - tail.size() + i])) != tail[i]) return false;
  return true;
}

void check_fields(const std::string& path, const std::string& f) {
  auto bad = [&](const std::string& why) {
    throw UsageError(path + ": bad raw .bin fields '" + f + "': " + why +
                     " (letters x y z, i = intensity, r = ring, t = time; e.g. xyzi, xyzir, xyzirt)");
  };
  for (size_t k = 0; k < f.size(); ++k) {
    if (!std::strchr(kLetters, f[k]) || f[k] == '\0') bad(std::string("unknown letter '") + f[k] + "'");
    if (f.find(f[k]) != k) bad(std::string("letter '") + f[k] + "' appears twice");
  }
  if (f.find('x') == std::string::npos || f.find('y') == std::string::npos ||
      f.find('z') == std::string::npos)
    bad("x, y and z are required");
}

std::string words_of(const std::string& fields) {
  std::string s;
  for (char c : fields) {
    s += s.empty() ? "" : " ";
    s += c == 'i' ? "intensity" : c == 'r' ? "ring" : c == 't' ? "time" : std::string(1, c);
  }
  return s;
}

float read_f32(const char* p) {
  float v;
  std::memcpy(&v, p, 4);
  return v;
}

}  // namespace

std::string bin_layout(const std::string& path, const std::string& fields) {
  if (!fields.empty()) {
    check_fields(path, fields);
    return fields;
  }
  return ends_with(path, ".pcd.bin") ? "xyzir" : "xyzi";
}

std::string bin_layout_name(const std::string& layout) {
  const std::string who = layout == "xyzi" ? "KITTI " : layout == "xyzir" ? "nuScenes " : "";
  return who + words_of(layout) + " (float32)";
}

PointCloud parse_bin(const std::string& b, const std::string& path, const std::string& layout) {
  const size_t record = 4 * layout.size();
  if (b.empty()) throw file_error(path, "empty point cloud (0 bytes)");
  if (b.size() % record != 0)
    throw file_error(path, "size " + std::to_string(b.size()) + " bytes is not a multiple of " +
                               std::to_string(record) + " (layout " + bin_layout_name(layout) +
                               "): truncated, oversized or another layout");
  const size_t n = b.size() / record;
  PointCloud c;
  c.has_intensity = layout.find('i') != std::string::npos;
  c.points.resize(n);
  if (layout.find('r') != std::string::npos) c.ring.resize(n);
  if (layout.find('t') != std::string::npos) c.time.resize(n);
  static_assert(sizeof(Point) == 16, "Point is x y z intensity, four floats");
  if (layout == "xyzi") {  // KITTI: the records are Points already
    std::memcpy(c.points.data(), b.data(), n * record);
    return c;
  }
  // One field at a time, as columns of the records.
  for (size_t f = 0; f < layout.size(); ++f) {
    const char* col = b.data() + 4 * f;
    const char l = layout[f];
    if (l == 'r') {
      for (size_t k = 0; k < n; ++k) c.ring[k] = checked_ring(read_f32(col + k * record), k, path);
    } else if (l == 't') {
      for (size_t k = 0; k < n; ++k) c.time[k] = read_f32(col + k * record);
    } else {
      float Point::*m = l == 'x' ? &Point::x : l == 'y' ? &Point::y : l == 'z' ? &Point::z : &Point::intensity;
      for (size_t k = 0; k < n; ++k) c.points[k].*m = read_f32(col + k * record);
    }
  }
  return c;
}

std::string encode_bin(const PointCloud& c, const std::string& path, const std::string& layout) {
  check_channels(c, path);
  // Writing made-up rings or times would pass them off as the sensor's.
  for (const char* need : {"ring", "time"}) {
    const bool wanted = layout.find(need[0]) != std::string::npos;
    if (wanted && (need[0] == 'r' ? !c.has_ring() : !c.has_time()))
      throw UsageError(path + ": layout " + bin_layout_name(layout) + " needs a " + need +
                       " per point and the cloud has none (choose fields without it, e.g. xyzi)");
  }
  std::string s(c.size() * 4 * layout.size(), '\0');
  char* out = &s[0];
  for (size_t k = 0; k < c.size(); ++k) {
    const Point& p = c.points[k];
    for (char f : layout) {
      const float v = f == 'x'   ? p.x
                      : f == 'y' ? p.y
                      : f == 'z' ? p.z
                      : f == 'i' ? (c.has_intensity ? p.intensity : 0.f)
                      : f == 'r' ? float(c.ring[k])
                                 : c.time[k];
      std::memcpy(out, &v, 4);
      out += 4;
    }
  }
  return s;
}

}  // namespace tulip
