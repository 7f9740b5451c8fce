// Beam tables of common sensors, from the manufacturers' manuals, row 0 = top
// beam (BeamModel::Uniform's and Ouster's convention).
#include "lidar/sensor_tables.h"

#include <cmath>

#include "util/error.h"

namespace tulip {

namespace {

// n elevations from `top` down to `bottom`, evenly spaced.
std::vector<float> uniform_table(double top, double bottom, int n) {
  std::vector<float> t(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) t[size_t(i)] = static_cast<float>(top - i * (top - bottom) / (n - 1));
  return t;
}

// Velodyne VLP-32C manual, vertical angles sorted from the top beam. The
// Velodyne driver numbers rings by elevation from the lowest beam.
const std::vector<float> kVlp32c = {15.f,   10.333f, 7.f,     4.667f,  3.333f, 2.333f, 1.667f,  1.333f,
                                    1.f,    0.667f,  0.333f,  0.f,     -0.333f, -0.667f, -1.f,   -1.333f,
                                    -1.667f, -2.f,   -2.333f, -2.667f, -3.f,   -3.333f, -3.667f, -4.f,
                                    -4.667f, -5.333f, -6.148f, -7.254f, -8.843f, -11.31f, -15.639f, -25.f};

// Hesai Pandar64 user manual, channel 1 (top, +14.882 deg) to channel 64
// (-24.897 deg). Hesai's ring field counts from the lowest beam: ring r is
// channel 64 - r. Dense (0.167 deg) near the horizon, 6 deg apart at the bottom.
const std::vector<float> kPandar64 = {
    14.882f, 11.032f, 8.059f,  5.057f,  3.04f,   2.028f,  1.86f,   1.688f,  1.522f,  1.351f,  1.184f,
    1.013f,  0.846f,  0.675f,  0.508f,  0.337f,  0.169f,  0.f,     -0.169f, -0.337f, -0.508f, -0.675f,
    -0.845f, -1.013f, -1.184f, -1.351f, -1.522f, -1.688f, -1.86f,  -2.028f, -2.198f, -2.365f, -2.536f,
    -2.7f,   -2.873f, -3.04f,  -3.21f,  -3.375f, -3.548f, -3.712f, -3.884f, -4.05f,  -4.221f, -4.385f,
    -4.558f, -4.72f,  -4.892f, -5.057f, -5.229f, -5.391f, -5.565f, -5.726f, -5.898f, -6.061f, -7.063f,
    -8.059f, -9.06f,  -9.885f, -11.032f, -12.006f, -12.974f, -13.93f, -18.889f, -24.897f};

struct TableSensor {
  const char* name;
  const char* sensor;
  int default_cols;
  RowSource rows;  // beams 2 deg apart bin cleanly by elevation; denser ones need the ring field
  float max_range, min_range;
};

SensorProfile table_base(const TableSensor& s, std::vector<float> table, int cols) {
  SensorProfile p;
  p.name = s.name;
  p.sensor = s.sensor;
  p.model = BeamModel::Uniform;
  p.row_source = s.rows;
  p.ring0_is_top = false;
  p.rows = p.full_rows = int(table.size());
  p.cols = cols > 0 ? cols : s.default_cols;
  p.max_range = s.max_range;
  p.min_range = s.min_range;
  p.valid_min = s.min_range / s.max_range;
  p.valid_max = 1.f;
  p.mc_threshold = 0.03f;
  p.elevation_deg = std::move(table);
  p.fov_up_deg = p.elevation_deg.front();
  p.fov_down_deg = p.elevation_deg.back();
  return p;
}

// Ouster's nominal geometry (the SDK's defaults for sensors without
// calibration): `shifts4` is the destaggering pattern of four consecutive
// beams at 1024 columns, scaled with the column count.
SensorProfile ouster_nominal(const char* name, const char* sensor, std::vector<float> table, const int (&shifts4)[4],
                             float azimuth_offset, float origin_mm, int cols) {
  if (cols <= 0) cols = 1024;
  if (cols != 512 && cols != 1024 && cols != 2048)
    throw UsageError(std::string(name) + " profile columns must be 512, 1024 or 2048 (the sensor's modes), not " +
                     std::to_string(cols));
  SensorProfile p;
  p.name = name;
  p.sensor = sensor;
  p.model = BeamModel::Ouster;
  p.row_source = RowSource::Ring;
  p.ring0_is_top = true;
  p.rows = p.full_rows = int(table.size());
  p.cols = cols;
  p.max_range = 120.f;
  p.min_range = 0.3f;
  p.valid_min = 0.3f / 120.f;
  p.valid_max = 1.f;
  p.mc_threshold = 0.0005f;
  for (int i = 0; i < p.rows; ++i) p.pixel_shift.push_back(shifts4[i % 4] * cols / 1024);
  p.elevation_deg = std::move(table);
  p.fov_up_deg = p.elevation_deg.front();
  p.fov_down_deg = p.elevation_deg.back();
  p.beam_azimuth_offset_deg = azimuth_offset;
  p.origin_offset_m = origin_mm / 1000.f;
  p.sensor_z_m = 0.03618f;
  return p;
}

}  // namespace

const std::vector<std::string>& sensor_table_names() {
  static const std::vector<std::string> n = {"vlp16", "vlp32c", "hdl32", "pandar64", "os1-64", "os1-128"};
  return n;
}

bool sensor_table_profile(const std::string& name, int cols, SensorProfile& out) {
  if (cols > 100000) throw UsageError(name + " profile columns must be at most 100000, not " + std::to_string(cols));
  if (name == "vlp16") {
    out = table_base({"vlp16", "Velodyne VLP-16", 1024, RowSource::Elevation, 100.f, 0.5f}, uniform_table(15, -15, 16),
                     cols);
  } else if (name == "vlp32c") {
    out = table_base({"vlp32c", "Velodyne VLP-32C", 1024, RowSource::Ring, 200.f, 0.5f}, kVlp32c, cols);
  } else if (name == "hdl32") {  // nuScenes' sensor; its points bin into the wrong beams by elevation
    out = table_base({"hdl32", "Velodyne HDL-32E", 1024, RowSource::Ring, 100.f, 1.f},
                     uniform_table(10.67, -30.67, 32), cols);
  } else if (name == "pandar64") {
    out = table_base({"pandar64", "Hesai Pandar64", 1800, RowSource::Ring, 200.f, 0.3f}, kPandar64, cols);
  } else if (name == "os1-64") {  // gen-1 OS1-64: 33.2 deg, beams at +-3.164 / +-1.055 deg azimuth
    out = ouster_nominal("os1-64", "Ouster OS1-64 (gen 1, nominal)", uniform_table(16.611, -16.611, 64),
                         {18, 12, 6, 0}, 3.164f, 12.163f, cols);
  } else if (name == "os1-128") {  // OS1-128: 42.4 deg, beams at +-4.2 / +-1.4 deg azimuth
    out = ouster_nominal("os1-128", "Ouster OS1-128 (nominal)", uniform_table(21.2, -21.2, 128), {24, 16, 8, 0},
                         4.2285f, 15.806f, cols);
  } else {
    return false;
  }
  return true;
}

}  // namespace tulip
