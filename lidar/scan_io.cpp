#include "lidar/scan_io.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "lidar/npy.h"
#include "lidar/scan_formats.h"
#include "util/atomic_file.h"
#include "util/error.h"

namespace tulip {

// ---- helpers shared by the formats (scan_formats.h) ----

bool next_line(const std::string& s, size_t& pos, std::string& line) {
  if (pos >= s.size()) return false;
  size_t end = s.find('\n', pos);
  if (end == std::string::npos) end = s.size();
  line.assign(s, pos, end - pos);
  pos = end + 1;
  if (!line.empty() && line.back() == '\r') line.pop_back();
  return true;
}

double parse_number(const std::string& s, size_t& pos, const std::string& path, const std::string& what) {
  while (pos < s.size() && std::isspace(static_cast<unsigned char>(s[pos]))) ++pos;
  if (pos >= s.size()) throw file_error(path, "truncated data: " + what + " is missing");
  const char* start = s.c_str() + pos;
  char* end = nullptr;
  const double v = std::strtod(start, &end);
  if (end == start || (*end != '\0' && !std::isspace(static_cast<unsigned char>(*end)))) {
    const size_t stop = s.find_first_of(" \t\r\n", pos);
    throw file_error(path, "bad number '" + s.substr(pos, std::min<size_t>(stop - pos, 40)) + "' in " + what);
  }
  pos += size_t(end - start);
  return v;
}

double read_scalar(const char* p, char kind, int size) {
  switch (kind) {
    case 'F':
      if (size == 4) {
        float v;
        std::memcpy(&v, p, 4);
        return v;
      } else {
        double v;
        std::memcpy(&v, p, 8);
        return v;
      }
    case 'I':
      if (size == 1) return static_cast<int8_t>(*p);
      if (size == 2) { int16_t v; std::memcpy(&v, p, 2); return v; }
      if (size == 4) { int32_t v; std::memcpy(&v, p, 4); return v; }
      { int64_t v; std::memcpy(&v, p, 8); return double(v); }
    default:
      if (size == 1) return static_cast<uint8_t>(*p);
      if (size == 2) { uint16_t v; std::memcpy(&v, p, 2); return v; }
      if (size == 4) { uint32_t v; std::memcpy(&v, p, 4); return v; }
      { uint64_t v; std::memcpy(&v, p, 8); return double(v); }
  }
}

static_assert(sizeof(Point) == 16 && offsetof(Point, x) == 0 && offsetof(Point, y) == 4 && offsetof(Point, z) == 8 &&
                  offsetof(Point, intensity) == 12,
              "Point is x, y, z, intensity float32, unpadded");
static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "files hold little-endian floats, as this host's memory");

ByteSpan xyzi_records(const PointCloud& c) { return {c.points.data(), c.size() * sizeof(Point)}; }

void append_points(std::string& s, const PointCloud& c, bool binary) {
  const size_t fields = c.has_intensity ? 4 : 3;
  if (binary) {
    const size_t start = s.size();
    s.resize(start + c.size() * fields * 4);
    char* p = &s[start];
    for (const Point& q : c.points) {
      std::memcpy(p, &q, fields * 4);  // the first `fields` floats of the record
      p += fields * 4;
    }
    return;
  }
  char buf[96];
  for (const Point& q : c.points) {
    const int len = c.has_intensity ? std::snprintf(buf, sizeof buf, "%.9g %.9g %.9g %.9g\n", q.x, q.y, q.z, q.intensity)
                                    : std::snprintf(buf, sizeof buf, "%.9g %.9g %.9g\n", q.x, q.y, q.z);
    s.append(buf, size_t(len));
  }
}

int checked_ring(double v, size_t k, const std::string& path) {
  if (!(v >= 0 && v <= kMaxRing && v == std::floor(v))) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.9g", v);
    throw file_error(path, "bad ring value " + std::string(buf) + " at point " + std::to_string(k) +
                               " (need a whole number 0.." + std::to_string(kMaxRing) + ")");
  }
  return int(v);
}

std::vector<float> time_in_seconds(const std::vector<double>& raw, bool nanoseconds) {
  const double scale = nanoseconds ? 1e-9 : 1.0;
  double lo = 0, hi = 0;
  if (!raw.empty()) lo = hi = raw[0] * scale;
  for (double t : raw) lo = std::min(lo, t * scale), hi = std::max(hi, t * scale);
  const double base = std::max(std::fabs(lo), std::fabs(hi)) > 1000.0 ? lo : 0.0;
  std::vector<float> out(raw.size());
  for (size_t k = 0; k < raw.size(); ++k) out[k] = float(raw[k] * scale - base);
  return out;
}

void check_channels(const PointCloud& c, const std::string& path) {
  if (c.has_ring() && c.ring.size() != c.size())
    throw file_error(path, "cloud has " + std::to_string(c.ring.size()) + " ring values for " +
                               std::to_string(c.size()) + " points");
  if (c.has_time() && c.time.size() != c.size())
    throw file_error(path, "cloud has " + std::to_string(c.time.size()) + " time values for " +
                               std::to_string(c.size()) + " points");
  for (size_t k = 0; k < c.ring.size(); ++k)
    if (c.ring[k] < 0 || c.ring[k] > kMaxRing)
      throw file_error(path, "ring " + std::to_string(c.ring[k]) + " of point " + std::to_string(k) +
                                 " is outside 0.." + std::to_string(kMaxRing));
}

namespace {

std::string extension(const std::string& path) {
  const auto slash = path.find_last_of('/');
  const auto dot = path.find_last_of('.');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return "";
  std::string e = path.substr(dot + 1);
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  return e;
}

[[noreturn]] void unknown_format(const std::string& path) {
  throw UsageError(path + ": unknown scan format (expected .bin, .pcd, .ply, .npy or .rimg)");
}

// Which layout a .npy range image has; false for point arrays.
bool npy_is_image(const std::vector<size_t>& s) {
  if (s.size() == 2) return s[1] != 3 && s[1] != 4;
  if (s.size() == 3) return s[2] == 2;
  return s.size() == 4;
}

std::string shape_text(const std::vector<size_t>& s) {
  std::string t = "(";
  for (size_t i = 0; i < s.size(); ++i) t += (i ? ", " : "") + std::to_string(s[i]);
  return t + ")";
}

PointCloud npy_points(const NpyArray& a, const std::string& path) {
  if (a.shape.size() != 2 || (a.dim(1) != 3 && a.dim(1) != 4))
    throw file_error(path, "npy shape " + shape_text(a.shape) + " is not a point array (N x 3 or N x 4)");
  if (a.dim(0) == 0) throw file_error(path, "empty point cloud (0 rows)");
  const size_t n = a.dim(0), k = a.dim(1);
  PointCloud c;
  c.has_intensity = k == 4;
  c.points.resize(n);
  for (size_t i = 0; i < n; ++i) {
    const float* r = &a.data[i * k];
    c.points[i] = {r[0], r[1], r[2], k == 4 ? r[3] : 0.f};
  }
  return c;
}

RangeImage npy_image(const NpyArray& a, const std::string& path) {
  const auto& s = a.shape;
  if (!npy_is_image(s))
    throw file_error(path, "npy shape " + shape_text(s) + " is not a range image (H x W, H x W x 2 or B x C x H x W)");
  size_t H, W, range_at, range_step, inten_at = 0;
  bool has_inten;
  if (s.size() == 2) {
    H = s[0], W = s[1], range_at = 0, range_step = 1, has_inten = false;
  } else if (s.size() == 3) {
    H = s[0], W = s[1], range_at = 0, range_step = 2, inten_at = 1, has_inten = true;
  } else {  // B x C x H x W: the first image; channel 1 (if any) is intensity
    if (s[0] == 0 || s[1] == 0) throw file_error(path, "npy shape " + shape_text(s) + " holds no image");
    H = s[2], W = s[3], range_at = 0, range_step = 1, inten_at = H * W, has_inten = s[1] >= 2;
  }
  if (H == 0 || W == 0) throw file_error(path, "empty range image " + shape_text(s));
  if (H > 100000 || W > 100000) throw file_error(path, "range image " + shape_text(s) + " is implausibly large");
  RangeImage img(static_cast<int>(H), static_cast<int>(W));
  for (size_t i = 0; i < H * W; ++i) {
    img.range[i] = a.data[range_at + i * range_step];
    if (has_inten) img.intensity[i] = a.data[inten_at + i * range_step];
  }
  return img;
}

// CARLA .rimg: uint64 H, W, then H*W float16 of the image flipped in both
// axes, column by column: I[r][c] = data[(W-1-c)*H + (H-1-r)].
RangeImage parse_rimg(const std::string& b, const std::string& path) {
  if (b.size() < 16) throw file_error(path, "truncated .rimg header (" + std::to_string(b.size()) + " bytes)");
  uint64_t H, W;
  std::memcpy(&H, b.data(), 8);
  std::memcpy(&W, b.data() + 8, 8);
  if (H == 0 || W == 0 || H > 100000 || W > 100000)
    throw file_error(path, ".rimg header has a bad size " + std::to_string(H) + " x " + std::to_string(W));
  const size_t need = 16 + size_t(H * W) * 2;
  if (b.size() < need)
    throw file_error(path, "truncated .rimg data: expected " + std::to_string(need) + " bytes, found " + std::to_string(b.size()));
  if (b.size() > need)
    throw file_error(path, "oversized .rimg file: " + std::to_string(b.size() - need) + " bytes after the image");
  RangeImage img(static_cast<int>(H), static_cast<int>(W));
  const char* d = b.data() + 16;
  for (size_t r = 0; r < H; ++r)
    for (size_t c = 0; c < W; ++c) {
      uint16_t h;
      std::memcpy(&h, d + 2 * ((W - 1 - c) * H + (H - 1 - r)), 2);
      img.range[r * W + c] = half_to_float(h);
    }
  return img;
}

std::string encode_rimg(const RangeImage& img) {
  const uint64_t H = uint64_t(img.rows), W = uint64_t(img.cols);
  std::string s(16 + size_t(H * W) * 2, '\0');
  std::memcpy(&s[0], &H, 8);
  std::memcpy(&s[8], &W, 8);
  for (size_t r = 0; r < H; ++r)
    for (size_t c = 0; c < W; ++c) {
      const uint16_t h = float_to_half(img.range[r * W + c]);
      std::memcpy(&s[16 + 2 * ((W - 1 - c) * H + (H - 1 - r))], &h, 2);
    }
  return s;
}

}  // namespace

ScanFormat format_from_extension(const std::string& path) {
  const std::string e = extension(path);
  if (e == "bin") return ScanFormat::Bin;
  if (e == "pcd") return ScanFormat::Pcd;
  if (e == "ply") return ScanFormat::Ply;
  if (e == "npy") return ScanFormat::Npy;
  if (e == "rimg") return ScanFormat::Rimg;
  return ScanFormat::Unknown;
}

PointCloud read_scan(const std::string& path, const ReadOptions& opt) {
  const ScanFormat f = format_from_extension(path);
  if (f == ScanFormat::Unknown) unknown_format(path);
  if (f == ScanFormat::Rimg) throw file_error(path, "is a range image, not a point cloud");
  const std::string layout = f == ScanFormat::Bin ? bin_layout(path, opt.bin_fields) : "";
  const std::string b = read_file(path);
  switch (f) {
    case ScanFormat::Bin:
      return parse_bin(b, path, layout);
    case ScanFormat::Pcd: return parse_pcd(b, path);
    case ScanFormat::Ply: return parse_ply(b, path);
    default: return npy_points(parse_npy(b, path), path);
  }
}

namespace {
// Files whose records are x y z intensity float32 are written from the
// points' own memory; other layouts are encoded first.
void write_bin_file(const std::string& path, const PointCloud& cloud, const std::string& layout, Durability d) {
  if (cloud.has_intensity && layout == "xyzi") {
    check_channels(cloud, path);
    write_atomic(path, {xyzi_records(cloud)}, d);
  } else {
    write_atomic(path, encode_bin(cloud, path, layout), d);
  }
}

void write_ply_file(const std::string& path, const PointCloud& cloud, bool binary, Durability d) {
  if (cloud.has_intensity && binary) {
    const std::string head = ply_header(cloud, true);
    write_atomic(path, {{head.data(), head.size()}, xyzi_records(cloud)}, d);
  } else {
    write_atomic(path, encode_ply(cloud, binary), d);
  }
}

void write_npy_cloud(const std::string& path, const PointCloud& cloud, Durability d) {
  if (cloud.has_intensity) {
    write_npy(path, &cloud.points.data()->x, {cloud.size(), 4}, d);
    return;
  }
  std::vector<float> flat;
  flat.reserve(cloud.size() * 3);
  for (const Point& q : cloud.points) flat.insert(flat.end(), {q.x, q.y, q.z});
  write_npy(path, flat.data(), {cloud.size(), 3}, d);
}
}  // namespace

void write_scan(const std::string& path, const PointCloud& cloud, const WriteOptions& opt) {
  const ScanFormat f = format_from_extension(path);
  if (f == ScanFormat::Unknown) unknown_format(path);
  if (f == ScanFormat::Rimg) throw UsageError(path + ": .rimg holds range images, not point clouds");
  if (cloud.size() == 0) throw file_error(path, "refusing to write an empty point cloud");
  switch (f) {
    case ScanFormat::Bin: write_bin_file(path, cloud, bin_layout(path, opt.bin_fields), opt.durability); break;
    case ScanFormat::Pcd: {
      if (opt.compress && !opt.binary)
        throw UsageError(path + ": PCD binary_compressed cannot also be ascii");
      const PcdData d = opt.compress ? PcdData::Compressed : opt.binary ? PcdData::Binary : PcdData::Ascii;
      write_atomic(path, encode_pcd(cloud, d, path), opt.durability);
      break;
    }
    case ScanFormat::Ply: write_ply_file(path, cloud, opt.binary, opt.durability); break;
    default: write_npy_cloud(path, cloud, opt.durability);
  }
}

bool is_range_image_file(const std::string& path) {
  const ScanFormat f = format_from_extension(path);
  if (f == ScanFormat::Rimg) return true;
  if (f != ScanFormat::Npy) return false;
  return npy_is_image(read_npy(path).shape);
}

RangeImage read_range_image(const std::string& path, bool normalized, float max_range) {
  const ScanFormat f = format_from_extension(path);
  RangeImage img;
  if (f == ScanFormat::Rimg) img = parse_rimg(read_file(path), path);
  else if (f == ScanFormat::Npy) img = npy_image(read_npy(path), path);
  else throw UsageError(path + ": range images are .npy or .rimg files");
  if (normalized)
    for (float& r : img.range) r *= max_range;
  return img;
}

void write_range_image(const std::string& path, const RangeImage& img, Durability durability) {
  if (img.rows <= 0 || img.cols <= 0 || img.range.size() != img.size())
    throw file_error(path, "refusing to write an empty or malformed range image");
  const ScanFormat f = format_from_extension(path);
  if (f == ScanFormat::Rimg) {
    write_atomic(path, encode_rimg(img), durability);
    return;
  }
  if (f != ScanFormat::Npy) throw UsageError(path + ": range images are written as .npy or .rimg");
  std::vector<float> hw2(img.size() * 2);
  for (size_t i = 0; i < img.size(); ++i) {
    hw2[2 * i] = img.range[i];
    hw2[2 * i + 1] = img.intensity.empty() ? 0.f : img.intensity[i];
  }
  write_npy(path, hw2.data(), {size_t(img.rows), size_t(img.cols), 2}, durability);
}

}  // namespace tulip
