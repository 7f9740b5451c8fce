// PLY, ascii and binary_little_endian: element vertex with x y z (float or
// double) and an optional intensity; other properties and later elements
// (faces..) are skipped.
#include <algorithm>
#include <cctype>
#include <cstdio>
#include <cstring>
#include <sstream>
#include <vector>

#include "lidar/scan_formats.h"
#include "util/error.h"

namespace tulip {

namespace {

struct PlyProperty {
  std::string name;
  char kind = 'F';  // F float, I signed, U unsigned
  int size = 4;
  size_t offset = 0;
};

struct PlyElement {
  std::string name;
  long long count = 0;
  bool has_list = false;
  std::vector<PlyProperty> props;
  size_t record = 0;  // bytes per binary record (scalar properties only)
};

bool ply_type(const std::string& t, char& kind, int& size) {
  static const struct {
    const char* name;
    char kind;
    int size;
  } types[] = {{"char", 'I', 1},   {"int8", 'I', 1},   {"uchar", 'U', 1},  {"uint8", 'U', 1},   {"short", 'I', 2},
               {"int16", 'I', 2},  {"ushort", 'U', 2}, {"uint16", 'U', 2}, {"int", 'I', 4},     {"int32", 'I', 4},
               {"uint", 'U', 4},   {"uint32", 'U', 4}, {"float", 'F', 4},  {"float32", 'F', 4}, {"double", 'F', 8},
               {"float64", 'F', 8}};
  for (const auto& e : types)
    if (t == e.name) {
      kind = e.kind;
      size = e.size;
      return true;
    }
  return false;
}

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  return s;
}

// Skip one element's records in the data section (scalar properties only).
void skip_element(const PlyElement& e, bool binary, const std::string& b, size_t& pos, const std::string& path) {
  if (e.count == 0) return;
  if (e.has_list)
    throw file_error(path, "PLY element '" + e.name + "' before 'vertex' has a list property (unsupported layout)");
  if (binary) {
    const size_t need = e.record * size_t(e.count);
    if (b.size() - pos < need) throw file_error(path, "truncated PLY data in element '" + e.name + "'");
    pos += need;
  } else {
    for (size_t k = 0; k < size_t(e.count) * e.props.size(); ++k) parse_number(b, pos, path, "PLY element " + e.name);
  }
}

struct PlyHeader {
  bool binary = false;
  std::vector<PlyElement> elements;
};

long long element_count(const std::string& name, const std::string& count, const std::string& path) {
  try {
    size_t used = 0;
    const long long n = std::stoll(count, &used);
    if (used != count.size() || n < 0) throw std::invalid_argument(count);
    return n;
  } catch (const std::exception&) {
    throw file_error(path, "PLY element '" + name + "' has a bad count '" + count + "'");
  }
}

void add_property(std::istringstream& ss, std::vector<PlyElement>& elems, const std::string& path) {
  if (elems.empty()) throw file_error(path, "PLY property before any element");
  PlyElement& e = elems.back();
  std::string type, name;
  ss >> type;
  if (type == "list") {
    if (e.name == "vertex") throw file_error(path, "PLY vertex list properties are not supported");
    e.has_list = true;
    return;
  }
  ss >> name;
  PlyProperty p;
  p.name = name;
  if (!ply_type(type, p.kind, p.size)) throw file_error(path, "unsupported PLY property type '" + type + "'");
  p.offset = e.record;
  e.record += size_t(p.size);
  e.props.push_back(p);
}

// The header up to end_header; `pos` then points at the data.
PlyHeader parse_header(const std::string& b, size_t& pos, const std::string& path) {
  auto header_line = [&]() -> std::string {
    std::string line;
    if (!next_line(b, pos, line)) throw file_error(path, "truncated PLY header (no end_header)");
    return line;
  };
  if (b.compare(0, 3, "ply") != 0 || header_line() != "ply") throw file_error(path, "not a PLY file (bad magic)");
  PlyHeader h;
  bool have_format = false;
  for (;;) {
    const std::string line = header_line();
    std::istringstream ss(line);
    std::string key;
    ss >> key;
    if (key.empty() || key == "comment" || key == "obj_info") continue;
    if (key == "end_header") break;
    if (key == "format") {
      std::string fmt, ver;
      ss >> fmt >> ver;
      if (fmt == "binary_big_endian") throw file_error(path, "PLY format binary_big_endian is not supported");
      if (fmt != "ascii" && fmt != "binary_little_endian") throw file_error(path, "unknown PLY format '" + fmt + "'");
      if (ver != "1.0") throw file_error(path, "unsupported PLY version '" + ver + "' (need 1.0)");
      h.binary = fmt == "binary_little_endian";
      have_format = true;
    } else if (key == "element") {
      PlyElement e;
      std::string count;
      ss >> e.name >> count;
      e.count = element_count(e.name, count, path);
      h.elements.push_back(e);
    } else if (key == "property") {
      add_property(ss, h.elements, path);
    } else {
      throw file_error(path, "unknown PLY header line '" + line + "'");
    }
  }
  if (!have_format) throw file_error(path, "PLY header has no format line");
  return h;
}

// Which vertex properties are x, y, z and the intensity (-1: none).
struct VertexFields {
  int x = -1, y = -1, z = -1, intensity = -1;
};

VertexFields vertex_fields(const PlyElement& v, const std::string& path) {
  VertexFields f;
  for (size_t i = 0; i < v.props.size(); ++i) {
    const std::string n = lower(v.props[i].name);
    int* slot = n == "x" ? &f.x : n == "y" ? &f.y : n == "z" ? &f.z
              : (n == "intensity" || n == "scalar_intensity") ? &f.intensity : nullptr;
    if (!slot) continue;
    if (*slot >= 0) throw file_error(path, "PLY vertex property '" + v.props[i].name + "' appears twice");
    if (slot != &f.intensity && v.props[i].kind != 'F')
      throw file_error(path, "PLY vertex property '" + v.props[i].name + "' must be float or double");
    *slot = int(i);
  }
  if (f.x < 0 || f.y < 0 || f.z < 0) throw file_error(path, "PLY vertex element lacks x, y and z");
  return f;
}

// The vertices at `pos`; `later_data`: elements with records follow them.
PointCloud read_vertices(const std::string& b, size_t pos, const PlyElement& v, const VertexFields& f, bool binary,
                         bool later_data, const std::string& path) {
  // The count against the bytes present before allocating: a binary vertex
  // takes `record` bytes, an ascii one at least one byte per property.
  const size_t n = size_t(v.count), have = b.size() - std::min(pos, b.size());
  const size_t per = binary ? v.record : std::max<size_t>(1, v.props.size());
  if (per > 0 && n > have / per)
    throw file_error(path, "truncated PLY data: the header claims " + std::to_string(n) + " vertices, the " +
                               std::to_string(have) + " bytes after it hold at most " + std::to_string(have / per));
  PointCloud cloud;
  cloud.has_intensity = f.intensity >= 0;
  cloud.points.resize(n);
  if (binary) {
    const size_t need = v.record * n;  // <= have: checked above
    if (have > need && !later_data)
      throw file_error(path, "oversized PLY file: " + std::to_string(have - need) + " bytes after the vertices");
    const char* base = b.data() + pos;
    auto get = [&](size_t k, int p) {
      return read_scalar(base + k * v.record + v.props[p].offset, v.props[p].kind, v.props[p].size);
    };
    for (size_t k = 0; k < n; ++k)
      cloud.points[k] = make_point([&](int p) { return get(k, p); }, f.x, f.y, f.z, f.intensity);
    return cloud;
  }
  std::vector<double> rec(v.props.size());
  for (size_t k = 0; k < n; ++k) {
    for (size_t t = 0; t < rec.size(); ++t) rec[t] = parse_number(b, pos, path, "PLY vertex " + std::to_string(k));
    cloud.points[k] = make_point([&](int p) { return rec[size_t(p)]; }, f.x, f.y, f.z, f.intensity);
  }
  if (!later_data && b.find_first_not_of(" \t\r\n", std::min(pos, b.size())) != std::string::npos)
    throw file_error(path, "oversized PLY file: data after the " + std::to_string(n) + " vertices");
  return cloud;
}

}  // namespace

PointCloud parse_ply(const std::string& b, const std::string& path) {
  size_t pos = 0;
  const PlyHeader h = parse_header(b, pos, path);
  const auto& elems = h.elements;
  size_t vi = elems.size();
  for (size_t i = 0; i < elems.size(); ++i)
    if (elems[i].name == "vertex") vi = i;
  if (vi == elems.size()) throw file_error(path, "PLY file has no vertex element");
  if (elems[vi].count == 0) throw file_error(path, "empty point cloud (element vertex 0)");
  const VertexFields fields = vertex_fields(elems[vi], path);
  for (size_t i = 0; i < vi; ++i) skip_element(elems[i], h.binary, b, pos, path);
  bool later_data = false;
  for (size_t i = vi + 1; i < elems.size(); ++i) later_data |= elems[i].count > 0;
  return read_vertices(b, pos, elems[vi], fields, h.binary, later_data, path);
}

std::string ply_header(const PointCloud& c, bool binary) {
  return std::string("ply\nformat ") + (binary ? "binary_little_endian" : "ascii") +
         " 1.0\ncomment written by tulip\nelement vertex " + std::to_string(c.size()) +
         "\nproperty float x\nproperty float y\nproperty float z\n" +
         (c.has_intensity ? "property float intensity\n" : "") + "end_header\n";
}

std::string encode_ply(const PointCloud& c, bool binary) {
  std::string s = ply_header(c, binary);
  append_points(s, c, binary);
  return s;
}

}  // namespace tulip
