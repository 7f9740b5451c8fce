// PCD v0.7 (PCL's format): DATA ascii, binary and binary_compressed, any
// field list. x y z (F4/F8) are required; intensity (any type), ring (any
// type holding whole numbers) and a time field are read when present; every other field,
// whatever its SIZE and COUNT, is skipped. Points with a NaN or infinite
// coordinate (the "no return" pixels of organized clouds) are dropped.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <sstream>
#include <vector>

#include "lidar/formats/lzf.h"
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
  size_t bytes() const { return size_t(size) * size_t(count); }
};

struct PcdHeader {
  std::vector<PcdField> fields;
  long long width = -1, height = -1, points = -1;
  bool has_version = false, has_size = false, has_type = false;
  std::string data;  // ascii, binary or binary_compressed
  size_t body = 0;   // offset of the data section in the file
  size_t record = 0, tokens = 0;
};

// Field index feeding each channel; -1 = absent.
struct PcdRoles {
  int x = -1, y = -1, z = -1, intensity = -1, ring = -1, time = -1;
};

std::vector<std::string> words(const std::string& line) {
  std::istringstream ss(line);
  std::vector<std::string> w;
  for (std::string t; ss >> t;) w.push_back(t);
  return w;
}

long long positive_int(const std::string& s, const std::string& path, const std::string& key,
                       bool allow_zero = false) {
  try {
    size_t used = 0;
    const long long v = std::stoll(s, &used);
    if (used == s.size() && (v > 0 || (allow_zero && v == 0))) return v;
  } catch (const std::exception&) {
  }
  throw file_error(path, "PCD header field " + key + " has a bad value '" + s + "'");
}

// SIZE, TYPE or COUNT: one entry per field.
void parse_field_attribute(const std::vector<std::string>& w, PcdHeader& h, const std::string& path) {
  const std::string& key = w[0];
  const size_t n = w.size() - 1;
  if (h.fields.empty()) throw file_error(path, "PCD header field " + key + " comes before FIELDS");
  if (n != h.fields.size())
    throw file_error(path, "PCD header field " + key + " has " + std::to_string(n) + " entries for " +
                               std::to_string(h.fields.size()) + " FIELDS");
  for (size_t i = 0; i < n; ++i) {
    const std::string& v = w[i + 1];
    if (key == "SIZE") {
      const long long s = positive_int(v, path, key);
      if (s != 1 && s != 2 && s != 4 && s != 8)
        throw file_error(path, "PCD SIZE " + v + " is not 1, 2, 4 or 8");
      h.fields[i].size = int(s);
    } else if (key == "TYPE") {
      if (v != "F" && v != "I" && v != "U") throw file_error(path, "PCD TYPE '" + v + "' is not F, I or U");
      h.fields[i].type = v[0];
    } else {
      const long long c = positive_int(v, path, key);
      if (c > 1000000) throw file_error(path, "PCD COUNT " + v + " is implausibly large");
      h.fields[i].count = int(c);
    }
  }
  if (key == "SIZE") h.has_size = true;
  if (key == "TYPE") h.has_type = true;
}

void parse_header_line(const std::vector<std::string>& w, PcdHeader& h, const std::string& path) {
  const std::string& key = w[0];
  const size_t n = w.size() - 1;
  if (key == "VERSION") {
    if (n != 1 || (w[1] != "0.7" && w[1] != ".7"))
      throw file_error(path, "unsupported PCD VERSION '" + (n ? w[1] : "") + "' (need 0.7)");
    h.has_version = true;
  } else if (key == "FIELDS") {
    if (n == 0) throw file_error(path, "PCD header field FIELDS is empty");
    h.fields.assign(n, PcdField{});
    for (size_t i = 0; i < n; ++i) h.fields[i].name = w[i + 1];
  } else if (key == "SIZE" || key == "TYPE" || key == "COUNT") {
    parse_field_attribute(w, h, path);
  } else if (key == "WIDTH" || key == "HEIGHT" || key == "POINTS") {
    if (n != 1) throw file_error(path, "PCD header field " + key + " needs one value");
    (key == "WIDTH" ? h.width : key == "HEIGHT" ? h.height : h.points) = positive_int(w[1], path, key, true);
  } else if (key == "VIEWPOINT") {
    if (n != 7) throw file_error(path, "PCD header field VIEWPOINT needs 7 values");
  } else if (key == "DATA") {
    if (n != 1) throw file_error(path, "PCD header field DATA needs one value");
    h.data = w[1];
    if (h.data != "ascii" && h.data != "binary" && h.data != "binary_compressed")
      throw file_error(path, "PCD DATA '" + h.data + "' is not ascii, binary or binary_compressed");
  } else {
    throw file_error(path, "unknown PCD header field '" + key + "'");
  }
}

void check_header(PcdHeader& h, const std::string& path) {
  if (!h.has_version) throw file_error(path, "PCD header has no VERSION");
  if (h.fields.empty()) throw file_error(path, "PCD header has no FIELDS");
  if (!h.has_size || !h.has_type)
    throw file_error(path, std::string("PCD header has no ") + (h.has_size ? "TYPE" : "SIZE"));
  if (h.width < 0 || h.height < 0)
    throw file_error(path, std::string("PCD header has no ") + (h.width < 0 ? "WIDTH" : "HEIGHT"));
  long long wh = 0;
  if (__builtin_mul_overflow(h.width, h.height, &wh))
    throw file_error(
        path, "PCD WIDTH*HEIGHT " + std::to_string(h.width) + "*" + std::to_string(h.height) + " overflows");
  if (h.points < 0) h.points = wh;
  if (h.points != wh)
    throw file_error(path,
                     "PCD POINTS " + std::to_string(h.points) + " != WIDTH*HEIGHT " + std::to_string(wh));
  if (h.points == 0) throw file_error(path, "empty point cloud (POINTS 0)");
  for (PcdField& f : h.fields) {
    if (f.type == 'F' && f.size != 4 && f.size != 8)
      throw file_error(path, "PCD field '" + f.name + "' is TYPE F with SIZE " + std::to_string(f.size));
    f.offset = h.record;
    f.token = h.tokens;
    h.record += f.bytes();
    h.tokens += size_t(f.count);
  }
}

PcdHeader parse_header(const std::string& b, const std::string& path) {
  PcdHeader h;
  size_t pos = 0;
  while (h.data.empty()) {
    std::string line;
    if (!next_line(b, pos, line)) throw file_error(path, "truncated PCD header (no DATA line)");
    const auto w = words(line);
    if (w.empty() || w[0][0] == '#') continue;
    parse_header_line(w, h, path);
  }
  h.body = pos;
  check_header(h, path);
  return h;
}

bool is_time_name(const std::string& n) {
  return n == "time" || n == "timestamp" || n == "t";
}

// x y z intensity must be single scalars; a ring or time field with COUNT
// > 1 is not per-point data and is left alone like any unknown field. The
// first time-like field wins when a file has several.
PcdRoles assign_roles(const PcdHeader& h, const std::string& path) {
  PcdRoles r;
  for (size_t i = 0; i < h.fields.size(); ++i) {
    const PcdField& f = h.fields[i];
    const std::string& n = f.name;
    int* slot = n == "x"           ? &r.x
                : n == "y"         ? &r.y
                : n == "z"         ? &r.z
                : n == "intensity" ? &r.intensity
                                   : nullptr;
    if (!slot) {
      if (n == "ring" && f.count == 1 && r.ring < 0) r.ring = int(i);
      if (is_time_name(n) && f.count == 1 && r.time < 0) r.time = int(i);
      continue;
    }
    if (*slot >= 0) throw file_error(path, "PCD field '" + n + "' appears twice");
    if (f.count != 1)
      throw file_error(path, "PCD field '" + n + "' has COUNT " + std::to_string(f.count) + " (need 1)");
    if (n != "intensity" && f.type != 'F')
      throw file_error(path, "PCD field '" + n + "' must be TYPE F (float), not " + std::string(1, f.type));
    *slot = int(i);
  }
  if (r.x < 0 || r.y < 0 || r.z < 0) throw file_error(path, "PCD FIELDS lack x, y and z");
  return r;
}

// The cloud from `n` records, get(k, f) giving field f of record k.
template <class Get>
PointCloud assemble(size_t n, const PcdHeader& h, const PcdRoles& r, Get&& get, const std::string& path) {
  PointCloud c;
  c.has_intensity = r.intensity >= 0;
  c.points.reserve(n);
  if (r.ring >= 0) c.ring.reserve(n);
  std::vector<double> t;
  if (r.time >= 0) t.reserve(n);
  for (size_t k = 0; k < n; ++k) {
    const Point p = make_point([&](int f) { return get(k, f); }, r.x, r.y, r.z, r.intensity);
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) continue;
    c.points.push_back(p);
    if (r.ring >= 0) c.ring.push_back(checked_ring(get(k, r.ring), k, path));
    if (r.time >= 0) t.push_back(get(k, r.time));
  }
  if (c.points.empty())
    throw file_error(path,
                     "no finite points: all " + std::to_string(n) + " have a NaN or infinite coordinate");
  if (r.time >= 0) c.time = time_in_seconds(t, h.fields[size_t(r.time)].type != 'F');
  return c;
}

PointCloud read_ascii(const std::string& b, const PcdHeader& h, const PcdRoles& r, const std::string& path) {
  // Each value takes at least a character and a separator: a bound on
  // POINTS from the bytes present, before anything is allocated.
  const size_t have = b.size() - std::min(h.body, b.size()), n = size_t(h.points);
  if (n > (have + 1) / (2 * h.tokens))
    throw file_error(path, "truncated PCD data: POINTS " + std::to_string(n) + " of " +
                               std::to_string(h.tokens) + " values cannot fit in the " +
                               std::to_string(have) + " bytes of ascii data");
  size_t pos = h.body;
  std::vector<double> rec(h.tokens);
  size_t done = 0;
  // assemble() asks for x of every record first and in order: parse each
  // record then, once, instead of holding all the text's numbers.
  auto get = [&](size_t k, int f) {
    while (done <= k) {
      for (double& v : rec) v = parse_number(b, pos, path, "PCD point " + std::to_string(done));
      ++done;
    }
    return rec[h.fields[size_t(f)].token];
  };
  PointCloud c = assemble(n, h, r, get, path);
  if (b.find_first_not_of(" \t\r\n", std::min(pos, b.size())) != std::string::npos)
    throw file_error(path, "oversized PCD file: data after POINTS " + std::to_string(n) + " records");
  return c;
}

PointCloud read_binary(const std::string& b, const PcdHeader& h, const PcdRoles& r, const std::string& path) {
  const size_t have = b.size() - std::min(h.body, b.size()), n = size_t(h.points);
  if (n > have / h.record)
    throw file_error(path, "truncated PCD data: POINTS " + std::to_string(n) + " x " +
                               std::to_string(h.record) + "-byte records need more than the " +
                               std::to_string(have) + " bytes found");
  if (have > n * h.record)
    throw file_error(
        path, "oversized PCD file: " + std::to_string(have - n * h.record) + " bytes after POINTS records");
  const char* base = b.data() + h.body;
  auto get = [&](size_t k, int f) {
    const PcdField& fd = h.fields[size_t(f)];
    return read_scalar(base + k * h.record + fd.offset, fd.type, fd.size);
  };
  return assemble(n, h, r, get, path);
}

uint32_t read_u32(const char* p) {
  uint32_t v;
  std::memcpy(&v, p, 4);
  return v;
}

// The decompressed data section; every size is checked before allocating.
std::string inflate_body(const std::string& b, const PcdHeader& h, const std::string& path) {
  const size_t have = b.size() - std::min(h.body, b.size()), n = size_t(h.points);
  if (have < 8)
    throw file_error(path, "truncated PCD binary_compressed data: " + std::to_string(have) +
                               " bytes, need 8 for the sizes");
  const uint32_t packed = read_u32(b.data() + h.body), raw = read_u32(b.data() + h.body + 4);
  if (packed > have - 8)
    throw file_error(path, "PCD compressed size " + std::to_string(packed) + " is larger than the " +
                               std::to_string(have - 8) + " bytes after it (truncated file)");
  // Some writers pad the file with zeros past the stream (PCL reads such
  // files); anything else there is not ours to ignore.
  const size_t tail = h.body + 8 + packed;
  if (b.find_first_not_of('\0', tail) != std::string::npos)
    throw file_error(path, "oversized PCD file: " + std::to_string(b.size() - tail) +
                               " bytes after the compressed data, not all zero padding");
  if (n > UINT32_MAX / h.record || raw != n * h.record)
    throw file_error(path, "PCD uncompressed size " + std::to_string(raw) + " does not match POINTS " +
                               std::to_string(n) + " x " + std::to_string(h.record) + "-byte records");
  if (raw > uint64_t(packed) * kLzfMaxExpansion)
    throw file_error(path, "PCD uncompressed size " + std::to_string(raw) + " cannot come from " +
                               std::to_string(packed) + " compressed bytes");
  std::string out(raw, '\0');
  const LzfResult z = lzf_decompress(b.data() + h.body + 8, packed, &out[0], out.size());
  if (z.error) throw file_error(path, std::string("corrupt PCD binary_compressed data: ") + z.error);
  if (z.produced != raw)
    throw file_error(path, "corrupt PCD binary_compressed data: decompresses to " +
                               std::to_string(z.produced) + " bytes, the header says " + std::to_string(raw));
  return out;
}

// The decompressed data is field-major: all values of field 0, then field 1...
PointCloud read_compressed(const std::string& b, const PcdHeader& h, const PcdRoles& r,
                           const std::string& path) {
  const std::string body = inflate_body(b, h, path);
  const size_t n = size_t(h.points);
  std::vector<size_t> start(h.fields.size());
  for (size_t f = 0, at = 0; f < h.fields.size(); at += h.fields[f].bytes() * n, ++f) start[f] = at;
  auto get = [&](size_t k, int f) {
    const PcdField& fd = h.fields[size_t(f)];
    return read_scalar(body.data() + start[size_t(f)] + k * fd.bytes(), fd.type, fd.size);
  };
  return assemble(n, h, r, get, path);
}

}  // namespace

PointCloud parse_pcd(const std::string& b, const std::string& path) {
  const PcdHeader h = parse_header(b, path);
  const PcdRoles r = assign_roles(h, path);
  if (h.data == "ascii") return read_ascii(b, h, r, path);
  if (h.data == "binary") return read_binary(b, h, r, path);
  return read_compressed(b, h, r, path);
}

// ---- writer ----

namespace {

enum class Column { X, Y, Z, Intensity, Ring, Time };

std::vector<Column> columns_of(const PointCloud& c) {
  std::vector<Column> cols{Column::X, Column::Y, Column::Z};
  if (c.has_intensity) cols.push_back(Column::Intensity);
  if (c.has_ring()) cols.push_back(Column::Ring);
  if (c.has_time()) cols.push_back(Column::Time);
  return cols;
}

std::string header_of(const std::vector<Column>& cols, size_t n, PcdData data) {
  static const char* names[] = {"x", "y", "z", "intensity", "ring", "time"};
  std::string fields, size, type, count;
  for (Column c : cols) {
    const bool ring = c == Column::Ring;
    fields += std::string(" ") + names[int(c)];
    size += ring ? " 2" : " 4";
    type += ring ? " U" : " F";
    count += " 1";
  }
  const char* kind = data == PcdData::Ascii    ? "ascii"
                     : data == PcdData::Binary ? "binary"
                                               : "binary_compressed";
  return "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS" + fields + "\nSIZE" + size +
         "\nTYPE" + type + "\nCOUNT" + count + "\nWIDTH " + std::to_string(n) +
         "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " + std::to_string(n) + "\nDATA " + kind + "\n";
}

// A float column of point k.
float float_value(const PointCloud& c, Column col, size_t k) {
  const Point& p = c.points[k];
  switch (col) {
    case Column::X:
      return p.x;
    case Column::Y:
      return p.y;
    case Column::Z:
      return p.z;
    case Column::Intensity:
      return p.intensity;
    default:
      return c.time[k];
  }
}

// Appends the binary value of one column of point k (float32, or uint16 ring).
void put_binary(std::string& s, const PointCloud& c, Column col, size_t k) {
  if (col == Column::Ring) {
    const uint16_t v = uint16_t(c.ring[k]);
    s.append(reinterpret_cast<const char*>(&v), 2);
    return;
  }
  const float v = float_value(c, col, k);
  s.append(reinterpret_cast<const char*>(&v), 4);
}

// "%.9g" gives back every float exactly.
void put_ascii(std::string& s, const PointCloud& c, const std::vector<Column>& cols, size_t k) {
  char buf[32];
  for (size_t i = 0; i < cols.size(); ++i) {
    const int len = cols[i] == Column::Ring
                        ? std::snprintf(buf, sizeof buf, "%d", c.ring[k])
                        : std::snprintf(buf, sizeof buf, "%.9g", double(float_value(c, cols[i], k)));
    if (i) s.push_back(' ');
    s.append(buf, size_t(len));
  }
  s.push_back('\n');
}

}  // namespace

std::string encode_pcd(const PointCloud& c, PcdData data, const std::string& path) {
  check_channels(c, path);
  const std::vector<Column> cols = columns_of(c);
  const size_t n = c.size();
  std::string s = header_of(cols, n, data);
  if (data == PcdData::Ascii) {
    for (size_t k = 0; k < n; ++k) put_ascii(s, c, cols, k);
    return s;
  }
  const size_t record = 4 * cols.size() - (c.has_ring() ? 2 : 0);
  if (data == PcdData::Binary) {
    s.reserve(s.size() + n * record);
    for (size_t k = 0; k < n; ++k)
      for (Column col : cols) put_binary(s, c, col, k);
    return s;
  }
  std::string raw;  // field-major, as PCL compresses it
  raw.reserve(n * record);
  for (Column col : cols)
    for (size_t k = 0; k < n; ++k) put_binary(raw, c, col, k);
  const std::string packed = lzf_compress(raw.data(), raw.size());
  if (raw.size() > UINT32_MAX || packed.size() > UINT32_MAX)  // the format's sizes are uint32
    throw file_error(path, "cloud is too large for PCD binary_compressed (over 4 GiB)");
  const uint32_t sizes[2] = {uint32_t(packed.size()), uint32_t(raw.size())};
  s.append(reinterpret_cast<const char*>(sizes), 8);
  return s + packed;
}

}  // namespace tulip
