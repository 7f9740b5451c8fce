// Per-format readers and writers behind lidar/scan_io.h (call those instead).
#pragma once
#include <string>
#include <vector>

#include "lidar/point_cloud.h"
#include "util/atomic_file.h"

namespace tulip {

enum class PcdData { Ascii, Binary, Compressed };  // DATA ascii, binary, binary_compressed

// `bytes` is the whole file; `path` names it in errors.
PointCloud parse_pcd(const std::string& bytes, const std::string& path);
std::string encode_pcd(const PointCloud& cloud, PcdData data, const std::string& path);

// Raw .bin records; `layout` is a checked field string from bin_layout() (scan_io.h).
PointCloud parse_bin(const std::string& bytes, const std::string& path, const std::string& layout);
std::string encode_bin(const PointCloud& cloud, const std::string& path, const std::string& layout);

PointCloud parse_ply(const std::string& bytes, const std::string& path);
std::string encode_ply(const PointCloud& cloud, bool binary);
std::string ply_header(const PointCloud& cloud, bool binary);  // what encode_ply puts before the points

// Shared by the text formats: the next whitespace-separated token of `s`
// from `pos` as a number; DataError naming `path` and `what` otherwise.
double parse_number(const std::string& s, size_t& pos, const std::string& path, const std::string& what);

// One header line from `pos` (without "\n" / "\r\n"); false at the end.
bool next_line(const std::string& s, size_t& pos, std::string& line);

// Appends the points as float32 records (x y z [intensity]) or "%.9g" text lines.
void append_points(std::string& out, const PointCloud& cloud, bool binary);

// The points' own memory: x y z intensity float32 records, little-endian,
// which is what binary files with those four fields hold, so it is written
// as it is.
ByteSpan xyzi_records(const PointCloud& cloud);

// Rings are stored as uint16 by our PCD writer, and as exact floats in .bin.
constexpr int kMaxRing = 65535;

// The ring value of point `k` read from a file: a whole number in
// 0..kMaxRing, else DataError naming `path`.
int checked_ring(double v, size_t k, const std::string& path);

// A file's per-point times as seconds: integer fields are nanoseconds
// (Ouster's `t`), float fields seconds. Clock times (beyond +-1000 s, e.g.
// Hesai's epoch `timestamp`) become offsets from the earliest one, so that
// float keeps microseconds.
std::vector<float> time_in_seconds(const std::vector<double>& raw, bool nanoseconds);

// DataError naming `path` unless ring and time are empty or hold one value
// per point, and every ring is in 0..kMaxRing.
void check_channels(const PointCloud& cloud, const std::string& path);

// Raw little-endian scalar of a type code ('F','I','U' + size in bytes) as double.
double read_scalar(const char* p, char kind, int size);

// A point from the fields ix, iy, iz, ii of one record, `field(i)` giving
// field i's value; ii < 0: no intensity (0).
template <class Field>
Point make_point(Field&& field, int ix, int iy, int iz, int ii) {
  return {float(field(ix)), float(field(iy)), float(field(iz)), ii >= 0 ? float(field(ii)) : 0.f};
}

}  // namespace tulip
