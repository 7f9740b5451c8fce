// Per-format readers and writers behind lidar/scan_io.h (call those instead).
#pragma once
#include <string>

#include "lidar/point_cloud.h"

namespace tulip {

// `bytes` is the whole file; `path` names it in errors.
PointCloud parse_pcd(const std::string& bytes, const std::string& path);
std::string encode_pcd(const PointCloud& cloud, bool binary);

PointCloud parse_ply(const std::string& bytes, const std::string& path);
std::string encode_ply(const PointCloud& cloud, bool binary);

// Shared by the text formats: the next whitespace-separated token of `s`
// from `pos` as a number; DataError naming `path` and `what` otherwise.
double parse_number(const std::string& s, size_t& pos, const std::string& path, const std::string& what);

// One header line from `pos` (without "\n" / "\r\n"); false at the end.
bool next_line(const std::string& s, size_t& pos, std::string& line);

// Appends the points as float32 records (x y z [intensity]) or "%.9g" text lines.
void append_points(std::string& out, const PointCloud& cloud, bool binary);

// Raw little-endian scalar of a type code ('F','I','U' + size in bytes) as double.
double read_scalar(const char* p, char kind, int size);

// A point from the fields ix, iy, iz, ii of one record, `field(i)` giving
// field i's value; ii < 0: no intensity (0).
template <class Field>
Point make_point(Field&& field, int ix, int iy, int iz, int ii) {
  return {float(field(ix)), float(field(iy)), float(field(iz)), ii >= 0 ? float(field(ii)) : 0.f};
}

}  // namespace tulip
