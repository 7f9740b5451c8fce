// Ouster metadata JSON, in the three layouts firmware has written over time.
#include <cmath>
#include <nlohmann/json.hpp>

#include "lidar/formats/ouster.h"
#include "util/atomic_file.h"
#include "util/error.h"

namespace tulip {

namespace {

using json = nlohmann::json;

struct Ctx {
  const std::string& path;
  DataError fail(const std::string& field, const std::string& why) const {
    return file_error(path, "metadata field `" + field + "` " + why);
  }
};

// The object holding `field`, searched in order; null when none has it.
const json* find_in(const std::vector<const json*>& objs, const std::string& field) {
  for (const json* o : objs)
    if (o && o->is_object() && o->contains(field) && !(*o)[field].is_null()) return &(*o)[field];
  return nullptr;
}

const json& need(const Ctx& c, const std::vector<const json*>& objs, const std::string& field) {
  const json* v = find_in(objs, field);
  if (!v) throw c.fail(field, "is missing");
  return *v;
}

double as_number(const Ctx& c, const json& v, const std::string& field) {
  if (!v.is_number()) throw c.fail(field, "is not a number");
  const double d = v.get<double>();
  if (!std::isfinite(d)) throw c.fail(field, "is not finite");
  return d;
}

int as_int(const Ctx& c, const json& v, const std::string& field, int lo, int hi) {
  const double d = as_number(c, v, field);
  if (d != std::floor(d) || d < lo || d > hi)
    throw c.fail(field, "must be an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  return int(d);
}

std::vector<double> numbers(const Ctx& c, const json& v, const std::string& field, size_t n) {
  if (!v.is_array()) throw c.fail(field, "is not an array");
  if (n && v.size() != n)
    throw c.fail(field, "has " + std::to_string(v.size()) + " entries, expected " + std::to_string(n));
  std::vector<double> out;
  for (const json& e : v) out.push_back(as_number(c, e, field));
  return out;
}

OusterProfile profile_from(const Ctx& c, const json& v, const std::string& field) {
  if (!v.is_string()) throw c.fail(field, "is not a string");
  const std::string s = v.get<std::string>();
  for (OusterProfile p : {OusterProfile::Legacy, OusterProfile::Single, OusterProfile::Dual, OusterProfile::LowData})
    if (s == ouster_profile_name(p)) return p;
  throw c.fail(field, "is \"" + s + "\", not a supported profile (LEGACY, RNG19_RFL8_SIG16_NIR16, "
                      "RNG19_RFL8_SIG16_NIR16_DUAL, RNG15_RFL8_NIR8)");
}

// "1024x10" -> 1024 columns; only the modes Ouster sensors have.
int columns_of_mode(const Ctx& c, const std::string& mode) {
  const size_t x = mode.find('x');
  const std::string cols = mode.substr(0, x);
  for (int w : {512, 1024, 2048, 4096})
    if (x != std::string::npos && cols == std::to_string(w)) return w;
  throw c.fail("lidar_mode", "is \"" + mode + "\", not one of 512x10, 512x20, 1024x10, 1024x20, 2048x10, 4096x5");
}

std::array<double, 16> transform(const Ctx& c, const json& v, const std::string& field) {
  const std::vector<double> m = numbers(c, v, field, 16);
  std::array<double, 16> t{};
  std::copy(m.begin(), m.end(), t.begin());
  return t;
}

// Ouster's defaults for sensors whose metadata predates `data_format` (gen-1
// OS1, fw < 2.0): LEGACY packets of 16 columns, rows staggered in fours by
// 0.35 deg steps at 1024 columns, beam origin 12.163 mm, lidar 36.18 mm above
// the sensor origin and turned 180 degrees about z.
void old_layout_defaults(const Ctx& c, const json& root, OusterMetadata& m) {
  m.profile = OusterProfile::Legacy;
  m.pixels_per_column = int(m.altitude_deg.size());
  m.columns_per_packet = 16;
  m.columns_per_frame = columns_of_mode(c, m.lidar_mode);
  m.column_first = 0, m.column_last = m.columns_per_frame - 1;
  const int step = m.columns_per_frame * 6 / 1024;
  for (int r = 0; r < m.pixels_per_column; ++r) m.pixel_shift_by_row.push_back((3 - r % 4) * step);
  m.defaulted = {"data_format"};
  if (const json* v = find_in({&root}, "lidar_origin_to_beam_origin_mm")) {
    m.beam_origin_mm = as_number(c, *v, "lidar_origin_to_beam_origin_mm");
  } else {
    m.beam_origin_mm = 12.163;
    m.defaulted.push_back("lidar_origin_to_beam_origin_mm");
  }
  if (const json* v = find_in({&root}, "lidar_to_sensor_transform")) {
    m.lidar_to_sensor = transform(c, *v, "lidar_to_sensor_transform");
  } else {
    m.lidar_to_sensor = {-1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1, 36.18, 0, 0, 0, 1};
    m.defaulted.push_back("lidar_to_sensor_transform");
  }
}

void data_format_fields(const Ctx& c, const std::vector<const json*>& fmt, OusterMetadata& m) {
  m.pixels_per_column = as_int(c, need(c, fmt, "pixels_per_column"), "pixels_per_column", 1, 512);
  m.columns_per_packet = as_int(c, need(c, fmt, "columns_per_packet"), "columns_per_packet", 1, 64);
  m.columns_per_frame = as_int(c, need(c, fmt, "columns_per_frame"), "columns_per_frame", 1, 8192);
  // fw 2.0-2.1 wrote no profile: those sensors only sent LEGACY packets.
  const json* prof = find_in(fmt, "udp_profile_lidar");
  m.profile = prof ? profile_from(c, *prof, "udp_profile_lidar") : OusterProfile::Legacy;
  for (double s : numbers(c, need(c, fmt, "pixel_shift_by_row"), "pixel_shift_by_row", 0)) {
    if (s != std::floor(s) || std::abs(s) >= m.columns_per_frame)
      throw c.fail("pixel_shift_by_row", "has an entry that is not a column shift within the frame");
    m.pixel_shift_by_row.push_back(int(s));
  }
  m.column_first = 0, m.column_last = m.columns_per_frame - 1;
  if (const json* w = find_in(fmt, "column_window")) {
    const std::vector<double> win = numbers(c, *w, "column_window", 2);
    for (double e : win)
      if (e != std::floor(e) || e < 0 || e >= m.columns_per_frame)
        throw c.fail("column_window", "entries must be columns in [0, columns_per_frame)");
    m.column_first = int(win[0]), m.column_last = int(win[1]);
  }
}

void beam_fields(const Ctx& c, const std::vector<const json*>& beams, OusterMetadata& m) {
  m.altitude_deg = numbers(c, need(c, beams, "beam_altitude_angles"), "beam_altitude_angles", 0);
  if (m.altitude_deg.empty() || m.altitude_deg.size() > 512)
    throw c.fail("beam_altitude_angles", "must have 1 to 512 entries");
  m.azimuth_deg = numbers(c, need(c, beams, "beam_azimuth_angles"), "beam_azimuth_angles", m.altitude_deg.size());
}

void check_consistent(const Ctx& c, const OusterMetadata& m) {
  if (m.altitude_deg.size() != size_t(m.pixels_per_column))
    throw c.fail("pixels_per_column", "is " + std::to_string(m.pixels_per_column) + " but beam_altitude_angles has " +
                                          std::to_string(m.altitude_deg.size()) + " beams");
  if (m.pixel_shift_by_row.size() != size_t(m.pixels_per_column))
    throw c.fail("pixel_shift_by_row", "has " + std::to_string(m.pixel_shift_by_row.size()) + " entries, expected " +
                                           std::to_string(m.pixels_per_column) + " (pixels_per_column)");
  if (m.columns_per_frame % m.columns_per_packet != 0)
    throw c.fail("columns_per_packet", "does not divide columns_per_frame");
  if (ouster_packet_bytes(m) > 65507) throw c.fail("columns_per_packet", "makes packets larger than a UDP datagram");
  const double* t = m.lidar_to_sensor.data();
  if (t[12] != 0 || t[13] != 0 || t[14] != 0 || t[15] != 1)
    throw c.fail("lidar_to_sensor_transform", "is not an affine transform (last row must be 0 0 0 1)");
}

}  // namespace

const char* ouster_profile_name(OusterProfile p) {
  switch (p) {
    case OusterProfile::Legacy: return "LEGACY";
    case OusterProfile::Single: return "RNG19_RFL8_SIG16_NIR16";
    case OusterProfile::Dual: return "RNG19_RFL8_SIG16_NIR16_DUAL";
    case OusterProfile::LowData: return "RNG15_RFL8_NIR8";
  }
  return "?";
}

size_t ouster_packet_bytes(const OusterMetadata& m) {
  const bool legacy = m.profile == OusterProfile::Legacy;
  const size_t pixel = legacy ? 12 : m.profile == OusterProfile::Dual ? 16 : m.profile == OusterProfile::Single ? 12 : 4;
  const size_t column = (legacy ? 16 + 4 : 12) + size_t(m.pixels_per_column) * pixel;
  return (legacy ? 0 : 32 + 32) + size_t(m.columns_per_packet) * column;
}

OusterMetadata parse_ouster_metadata(const std::string& text, const std::string& path) {
  const Ctx c{path};
  json root;
  try {
    root = json::parse(text);
  } catch (const json::exception& e) {
    throw file_error(path, std::string("not valid JSON: ") + e.what());
  }
  if (!root.is_object()) throw file_error(path, "metadata is not a JSON object");
  auto sub = [&](const char* k) { return root.contains(k) && root[k].is_object() ? &root[k] : nullptr; };
  const json *beams = sub("beam_intrinsics"), *lidar = sub("lidar_intrinsics"), *config = sub("config_params");
  const json* fmt = sub("lidar_data_format") ? sub("lidar_data_format") : sub("data_format");
  OusterMetadata m;
  m.path = path;
  beam_fields(c, {beams, &root}, m);
  const json& mode = need(c, {config, &root}, "lidar_mode");
  if (!mode.is_string()) throw c.fail("lidar_mode", "is not a string");
  m.lidar_mode = mode.get<std::string>();
  if (const json* port = find_in({config, &root}, "udp_port_lidar")) {
    if (!(port->is_string() && port->get<std::string>().empty()))  // "" = not configured
      m.udp_port_lidar = as_int(c, *port, "udp_port_lidar", 0, 65535);
    if (m.udp_port_lidar == 0) m.udp_port_lidar = 7502;  // 0 = the sensor's default
  }
  if (!fmt) {
    old_layout_defaults(c, root, m);
  } else {
    data_format_fields(c, {fmt, config}, m);
    m.beam_origin_mm = as_number(c, need(c, {beams, &root}, "lidar_origin_to_beam_origin_mm"),
                                 "lidar_origin_to_beam_origin_mm");
    if (const json* b2l = find_in({beams, &root}, "beam_to_lidar_transform"))
      m.beam_origin_z_mm = transform(c, *b2l, "beam_to_lidar_transform")[11];
    m.lidar_to_sensor =
        transform(c, need(c, {lidar, &root}, "lidar_to_sensor_transform"), "lidar_to_sensor_transform");
    if (columns_of_mode(c, m.lidar_mode) != m.columns_per_frame)
      throw c.fail("columns_per_frame", "is " + std::to_string(m.columns_per_frame) + " but lidar_mode is " +
                                            m.lidar_mode);
  }
  check_consistent(c, m);
  return m;
}

OusterMetadata read_ouster_metadata(const std::string& path) { return parse_ouster_metadata(read_file(path), path); }

}  // namespace tulip
