#include "lidar/profile.h"

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "lidar/formats/ouster.h"
#include "lidar/npy.h"
#include "lidar/sensor_tables.h"
#include "util/atomic_file.h"
#include "util/error.h"

namespace tulip {

namespace {

bool one_of(int v, std::initializer_list<int> allowed) {
  for (int a : allowed)
    if (a == v) return true;
  return false;
}

// numpy.linspace(start, stop, n)[i] in float64, as the CARLA reference builds its angles.
double linspace_at(double start, double stop, int n, int i) {
  if (n == 1) return start;
  if (i == n - 1) return stop;
  const double step = (stop - start) / (n - 1);
  return i * step + start;
}

SensorProfile kitti_profile() {
  SensorProfile p;
  p.name = "kitti";
  p.sensor = "Velodyne HDL-64E (KITTI)";
  p.model = BeamModel::Kitti;
  p.row_source = RowSource::Elevation;
  p.rows = p.full_rows = 64;
  p.cols = 1024;
  p.max_range = 80.f;
  p.min_range = 2.f;
  p.clip_range = 120.f;  // the reference's raw .bin rule
  p.valid_min = 2.f / 80.f;
  p.valid_max = 1.f;
  p.fov_up_deg = 2.f;
  p.fov_down_deg = -24.8f;
  p.mc_threshold = 0.03f;
  return p;
}

SensorProfile durlar_profile() {
  SensorProfile p;
  p.name = "durlar";
  p.sensor = "Ouster OS1-128 (DurLAR)";
  p.model = BeamModel::Ouster;
  p.row_source = RowSource::PointOrder;  // DurLAR's .bin files are whole staggered frames
  p.ring0_is_top = true;
  p.rows = p.full_rows = 128;
  p.cols = 2048;
  p.max_range = 120.f;
  p.min_range = 0.3f;
  p.valid_min = 0.3f / 120.f;
  p.valid_max = 1.f;
  p.elevation_deg = durlar_elevation_table();
  p.pixel_shift = durlar_pixel_shift();
  p.fov_up_deg = p.elevation_deg.front();
  p.fov_down_deg = p.elevation_deg.back();
  p.beam_azimuth_offset_deg = 4.2285f;
  p.origin_offset_m = 0.015806f;
  p.sensor_z_m = 0.03618f;
  p.mc_threshold = 0.0005f;
  return p;
}

SensorProfile carla_profile(int rows, int cols) {
  SensorProfile p;
  p.name = "carla";
  p.sensor = "CARLA (ILN's set)";
  p.model = BeamModel::Carla;
  p.row_source = RowSource::Elevation;
  p.rows = p.full_rows = rows;
  p.cols = cols;
  p.max_range = 80.f;
  p.min_range = 2.f;
  p.valid_min = 2.f / 80.f;
  p.valid_max = 1.f;
  p.fov_up_deg = 15.f;
  p.fov_down_deg = -15.f;
  p.mc_threshold = 0.03f;
  return p;
}

// Image rows given for kitti/durlar: the full grid, or a low-res divisor of it.
SensorProfile with_rows(SensorProfile p, int rows, int cols, const std::string& allowed) {
  if (cols > 0 && cols != p.cols)
    throw UsageError(p.name + " profile has " + std::to_string(p.cols) + " columns, not " + std::to_string(cols));
  if (rows <= 0 || rows == p.rows) return p;
  if (rows < p.full_rows && p.full_rows % rows == 0) return p.downsampled(p.full_rows / rows);
  throw UsageError(p.name + " profile has " + std::to_string(p.full_rows) + " rows (or " + allowed +
                   " for low-res inputs), not " + std::to_string(rows));
}

// "32, 16 or 8": the low-res row counts (every 2nd, 4th, 8th row) of a full grid.
std::string low_res_rows(int full) {
  std::string s;
  for (int f : {2, 4, 8})
    if (full % f == 0 && full / f >= 1) s += (s.empty() ? "" : f == 8 ? " or " : ", ") + std::to_string(full / f);
  return s.empty() ? "none" : s;
}

// The JSON keys only an Ouster sensor metadata file has (any firmware's layout).
bool is_ouster_metadata(const nlohmann::json& j) {
  for (const char* k : {"beam_altitude_angles", "lidar_data_format", "data_format", "beam_intrinsics"})
    if (j.contains(k)) return true;
  return false;
}

// Optional "row_source" / "ring0" keys of a custom profile.
void read_row_keys(const nlohmann::json& j, const std::string& path, SensorProfile& p) {
  auto text = [&](const char* key, std::initializer_list<const char*> allowed) -> std::string {
    if (!j.contains(key)) return "";
    const std::string v = j[key].is_string() ? j[key].get<std::string>() : "";
    for (const char* a : allowed)
      if (v == a) return v;
    std::string list;
    for (const char* a : allowed) list += std::string(list.empty() ? "" : " or ") + "'" + a + "'";
    throw file_error(path, std::string("profile field '") + key + "' must be " + list);
  };
  const std::string rows = text("row_source", {"elevation", "ring"});
  if (!rows.empty()) p.row_source = rows == "ring" ? RowSource::Ring : RowSource::Elevation;
  const std::string ring0 = text("ring0", {"top", "bottom"});
  if (!ring0.empty()) p.ring0_is_top = ring0 == "top";
}

std::vector<float> read_elevation_file(const std::string& path) {
  if (path.size() > 4 && path.substr(path.size() - 4) == ".npy") return read_npy(path).data;
  std::string text = read_file(path);
  for (char& c : text)
    if (c == ',') c = ' ';
  std::istringstream ss(text);
  std::vector<float> v;
  std::string tok;
  while (ss >> tok) {
    try {
      size_t used = 0;
      v.push_back(std::stof(tok, &used));
      if (used != tok.size()) throw std::invalid_argument(tok);
    } catch (const std::exception&) {
      throw file_error(path, "elevation table entry '" + tok + "' is not a number");
    }
  }
  return v;
}

// A profile .json's top-level object; errors name the file.
nlohmann::json read_json_object(const std::string& path) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(read_file(path));
  } catch (const nlohmann::json::exception& e) {
    throw file_error(path, std::string("not valid JSON: ") + e.what());
  }
  if (!j.is_object()) throw file_error(path, "profile must be a JSON object");
  return j;
}

// A custom profile's fields, read with errors naming the file and the field.
struct ProfileFields {
  const nlohmann::json& j;
  const std::string& path;

  double number(const char* key, bool required, double fallback) const {
    if (!j.contains(key)) {
      if (required) throw file_error(path, std::string("profile has no '") + key + "' field");
      return fallback;
    }
    if (!j[key].is_number()) throw file_error(path, std::string("profile field '") + key + "' must be a number");
    return j[key].get<double>();
  }
  int integer(const char* key) const {
    const double v = number(key, true, 0);
    if (v != std::floor(v) || v < 1 || v > 100000)
      throw file_error(path, std::string("profile field '") + key + "' must be a positive integer");
    return static_cast<int>(v);
  }
};

// max_range (required), min_range (default 0) and the valid interval.
void read_ranges(const ProfileFields& f, SensorProfile& p) {
  p.max_range = static_cast<float>(f.number("max_range", true, 0));
  p.min_range = static_cast<float>(f.number("min_range", false, 0));
  if (!(p.max_range > 0)) throw file_error(f.path, "profile field 'max_range' must be > 0");
  if (p.min_range < 0 || p.min_range >= p.max_range)
    throw file_error(f.path, "profile field 'min_range' must be in [0, max_range)");
  p.valid_min = p.min_range / p.max_range;
  p.valid_max = 1.f;
}

// "elevation_table" (degrees) or "elevation_file" (relative to the profile):
// one entry a row, strictly decreasing; the field of view follows from it.
void read_elevations(const ProfileFields& f, SensorProfile& p) {
  const nlohmann::json& j = f.j;
  if (j.contains("elevation_table")) {
    if (!j["elevation_table"].is_array()) throw file_error(f.path, "profile field 'elevation_table' must be an array");
    for (auto& v : j["elevation_table"]) {
      if (!v.is_number()) throw file_error(f.path, "profile field 'elevation_table' must hold numbers");
      p.elevation_deg.push_back(v.get<float>());
    }
  } else {
    if (!j["elevation_file"].is_string()) throw file_error(f.path, "profile field 'elevation_file' must be a path");
    std::string file = j["elevation_file"].get<std::string>();
    const auto slash = f.path.find_last_of('/');
    if (!file.empty() && file[0] != '/' && slash != std::string::npos) file = f.path.substr(0, slash + 1) + file;
    p.elevation_deg = read_elevation_file(file);
  }
  if (int(p.elevation_deg.size()) != p.rows)
    throw file_error(f.path, "elevation table has " + std::to_string(p.elevation_deg.size()) + " entries for " +
                                 std::to_string(p.rows) + " rows");
  for (size_t i = 1; i < p.elevation_deg.size(); ++i)
    if (!(p.elevation_deg[i] < p.elevation_deg[i - 1]))
      throw file_error(f.path, "elevation table must decrease strictly (row 0 is the top beam)");
  p.fov_up_deg = p.elevation_deg.front();
  p.fov_down_deg = p.elevation_deg.back();
}

}  // namespace

SensorProfile SensorProfile::downsampled(int factor) const {
  if (factor < 1 || rows % factor != 0)
    throw UsageError("profile " + name + ": cannot keep every " + std::to_string(factor) + "th of " +
                     std::to_string(rows) + " rows");
  SensorProfile p = *this;
  p.rows = rows / factor;
  p.row_stride = row_stride * factor;
  return p;
}

float SensorProfile::elevation_of_full_row(int i) const {
  switch (model) {
    case BeamModel::Kitti: {
      // float32(i * 26.8/(H-1)) - 24.8 in float32, as the reference.
      const float a = static_cast<float>(i * (26.8 / (full_rows - 1)));
      return a - 24.8f;
    }
    case BeamModel::Carla:
      return static_cast<float>(linspace_at(fov_down_deg, fov_up_deg, full_rows, i));
    case BeamModel::Ouster:
      return elevation_deg.at(size_t(i));
    case BeamModel::Uniform:
      if (!elevation_deg.empty()) return elevation_deg.at(size_t(i));
      if (full_rows == 1) return fov_up_deg;
      return static_cast<float>(fov_up_deg - double(i) * (double(fov_up_deg) - fov_down_deg) / (full_rows - 1));
  }
  return 0.f;
}

float SensorProfile::elevation_of_row(int row) const { return elevation_of_full_row(row * row_stride); }

int SensorProfile::shift_of_row(int row) const {
  if (pixel_shift.empty()) return 0;
  return pixel_shift.at(size_t(row) * size_t(row_stride));
}

const char* row_source_name(RowSource s) {
  switch (s) {
    case RowSource::Elevation: return "elevation";
    case RowSource::Ring: return "ring";
    case RowSource::PointOrder: return "point order";
  }
  return "?";
}

bool SensorProfile::rows_ascend() const {
  return full_rows > 1 && elevation_of_full_row(0) < elevation_of_full_row(full_rows - 1);
}

int SensorProfile::full_row_of_ring(int ring) const {
  if (ring < 0 || ring >= full_rows) return -1;
  const bool ring_order_is_row_order = ring0_is_top != rows_ascend();
  return ring_order_is_row_order ? ring : full_rows - 1 - ring;
}

std::string builtin_profile_names() {
  std::string s = "kitti, hdl64, durlar, carla";
  for (const std::string& n : sensor_table_names()) s += ", " + n;
  return s;
}

SensorProfile builtin_profile(const std::string& name, int rows, int cols) {
  if (name == "kitti") return with_rows(kitti_profile(), rows, cols, "16 or 32");
  if (name == "hdl64") {  // the reference's KITTI geometry under the sensor's name
    SensorProfile p = with_rows(kitti_profile(), rows, cols, "16 or 32");
    p.name = "hdl64";
    return p;
  }
  if (name == "durlar") return with_rows(durlar_profile(), rows, cols, "32 or 64");
  if (name == "carla") {
    const int r = rows > 0 ? rows : 128, c = cols > 0 ? cols : 2048;
    if (!one_of(r, {16, 32, 64, 128, 256}))
      throw UsageError("carla profile rows must be 16, 32, 64, 128 or 256, not " + std::to_string(r));
    if (!one_of(c, {1024, 2048, 4096}))
      throw UsageError("carla profile columns must be 1024, 2048 or 4096, not " + std::to_string(c));
    return carla_profile(r, c);
  }
  SensorProfile p;
  if (sensor_table_profile(name, cols, p)) return with_rows(p, rows, 0, low_res_rows(p.full_rows));
  throw UsageError("unknown profile '" + name + "' (builtin: " + builtin_profile_names() + "; or a .json file)");
}

SensorProfile load_profile(const std::string& path) {
  const nlohmann::json j = read_json_object(path);
  if (is_ouster_metadata(j)) {
    const std::string stem = path.substr(path.find_last_of('/') + 1);
    return ouster_profile(parse_ouster_metadata(j.dump(), path), stem.substr(0, stem.rfind('.')));
  }
  const ProfileFields f{j, path};
  SensorProfile p;
  p.model = BeamModel::Uniform;
  p.name = j.contains("name") && j["name"].is_string() ? j["name"].get<std::string>() : path;
  p.rows = p.full_rows = f.integer("rows");
  p.cols = f.integer("cols");
  read_ranges(f, p);
  p.mc_threshold = static_cast<float>(f.number("mc_threshold", false, 0.03));
  if (j.contains("elevation_table") || j.contains("elevation_file")) {
    read_elevations(f, p);
  } else {
    p.fov_up_deg = static_cast<float>(f.number("fov_up", true, 0));
    p.fov_down_deg = static_cast<float>(f.number("fov_down", true, 0));
    if (!(p.fov_up_deg > p.fov_down_deg) && p.rows > 1) throw file_error(path, "profile needs fov_up > fov_down");
    if (p.fov_up_deg > 90 || p.fov_down_deg < -90) throw file_error(path, "profile field of view must lie in [-90, 90]");
  }
  read_row_keys(j, path, p);
  return p;
}

SensorProfile ouster_profile(const OusterMetadata& m, const std::string& name) {
  const int H = m.pixels_per_column, W = m.columns_per_frame;
  if (H < 1 || W < 1 || m.altitude_deg.size() != size_t(H) || m.azimuth_deg.size() != size_t(H) ||
      m.pixel_shift_by_row.size() != size_t(H))
    throw file_error(m.path, "metadata does not give one beam altitude, azimuth and pixel shift per row");
  SensorProfile p;
  p.name = name;
  p.sensor = "Ouster (" + m.path + ")";
  p.model = BeamModel::Ouster;
  p.row_source = RowSource::Ring;
  p.ring0_is_top = true;
  p.rows = p.full_rows = H;
  p.cols = W;
  p.max_range = 120.f;  // DurLAR's normalization for the same sensor family
  p.min_range = 0.3f;
  p.valid_min = 0.3f / 120.f;
  p.valid_max = 1.f;
  p.mc_threshold = 0.0005f;
  double offset = 0;
  for (int v = 0; v < H; ++v) {
    if (v > 0 && !(m.altitude_deg[size_t(v)] < m.altitude_deg[size_t(v) - 1]))
      throw file_error(m.path, "beam altitudes must decrease strictly from beam 0 (the top beam)");
    p.elevation_deg.push_back(static_cast<float>(m.altitude_deg[size_t(v)]));
    p.pixel_shift.push_back(m.pixel_shift_by_row[size_t(v)]);
    // Destaggered column u of beam v looks at encoder(u) + shift*360/W - azimuth:
    // one common offset, the mean, leaves each beam within a few hundredths of a degree.
    offset += m.pixel_shift_by_row[size_t(v)] * 360.0 / W - m.azimuth_deg[size_t(v)];
  }
  p.fov_up_deg = p.elevation_deg.front();
  p.fov_down_deg = p.elevation_deg.back();
  p.beam_azimuth_offset_deg = static_cast<float>(offset / H);
  p.origin_offset_m = static_cast<float>(m.beam_origin_mm / 1000.0);
  p.sensor_z_m = static_cast<float>(m.lidar_to_sensor[11] / 1000.0);
  return p;
}

SensorProfile resolve_profile(const std::string& name_or_path, int rows, int cols) {
  const bool is_json = name_or_path.size() > 5 && name_or_path.substr(name_or_path.size() - 5) == ".json";
  if (!is_json) return builtin_profile(name_or_path, rows, cols);
  SensorProfile p = load_profile(name_or_path);
  if (cols > 0 && cols != p.cols)
    throw UsageError(name_or_path + ": profile has " + std::to_string(p.cols) + " columns, not " + std::to_string(cols));
  if (rows > 0 && rows != p.rows) {
    if (rows < p.rows && p.rows % rows == 0) return p.downsampled(p.rows / rows);
    throw UsageError(name_or_path + ": profile has " + std::to_string(p.rows) + " rows, not " + std::to_string(rows));
  }
  return p;
}

}  // namespace tulip
