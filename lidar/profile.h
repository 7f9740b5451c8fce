// Sensor profiles: beam geometry + normalization + valid range.
#pragma once
#include <string>
#include <vector>

namespace tulip {

// How pixels map to directions.
enum class BeamModel {
  Kitti,    // HDL-64E as the reference: row 0 lowest, v = i*26.8/(H-1) - 24.8, the `j+1` column quirk
  Carla,    // linspace(fov_down, fov_up, H), h = linspace(-180, 180, W, endpoint=false)
  Ouster,   // elevation table (row 0 top), beam azimuth offset, lidar origin offset, destaggering
  Uniform,  // custom: paper Eq. 1, rows uniform over [fov_down, fov_up] (or elevation table), row 0 top
};

// Where project() takes a point's row from; columns always come from azimuth
// (or, for PointOrder, from the index too).
enum class RowSource {
  Elevation,   // the point's elevation: kitti/carla bins, else the nearest beam of the table
  Ring,        // the point's `ring` field, numbered in the sensor's beam order (ring0_is_top)
  PointOrder,  // the point's index: an Ouster frame of rows x cols points in the staggered order
};
const char* row_source_name(RowSource s);  // "elevation", "ring", "point order"

struct SensorProfile {
  std::string name;  // "kitti", "durlar", "carla", "vlp16", ..., or the custom file's name
  std::string sensor;  // what it models, for messages ("Hesai Pandar64"); may be empty
  BeamModel model = BeamModel::Uniform;
  RowSource row_source = RowSource::Elevation;
  // The sensor's ring numbering: ring 0 is its top beam (Ouster) or its lowest
  // (the Velodyne and Hesai drivers). With row_source Ring, ring k is the k-th
  // full-grid row counted from that end.
  bool ring0_is_top = false;
  int rows = 64, cols = 1024;   // this image's size
  int row_stride = 1;           // >1 for a low-res profile: row i is row i*row_stride of the full grid
  int full_rows = 64;           // rows of the full (high-res) beam grid = rows*row_stride
  float max_range = 80.f;       // normalization divisor (m)
  float min_range = 0.f;        // valid interval lower bound (m)
  // project(): ranges above clip_range (when > 0) or below clip_min_range
  // become 0 while the intensity is kept (the reference's order of operations).
  float clip_range = 0.f;
  float clip_min_range = 0.f;
  float valid_min = 0.f;        // kept interval on normalized predictions
  float valid_max = 1.f;
  float fov_up_deg = 2.f, fov_down_deg = -24.8f;     // Kitti/Carla/Uniform without table
  std::vector<float> elevation_deg;                  // per full-grid row (Ouster; optional for Uniform)
  std::vector<int> pixel_shift;                      // per full-grid row (Ouster destaggering)
  float beam_azimuth_offset_deg = 0.f;               // Ouster: 4.2285
  float origin_offset_m = 0.f;                       // Ouster: 0.015806 (beam-to-centre distance)
  float sensor_z_m = 0.f;                            // Ouster: 0.03618
  float mc_threshold = 0.03f;                        // MC-dropout λ

  // The profile of rows 0, f, 2f, ... of this one (the network's input).
  SensorProfile downsampled(int factor) const;
  // Elevation (degrees) of image row `row` of this profile.
  float elevation_of_row(int row) const;
  // Elevation (degrees) of row `full_row` of the full beam grid.
  float elevation_of_full_row(int full_row) const;
  // Pixel shift of image row `row` (Ouster destaggering; 0 otherwise).
  int shift_of_row(int row) const;
  // Row 0 is the lowest beam (kitti, carla, ascending tables).
  bool rows_ascend() const;
  // Full-grid row of ring `ring` of this sensor's numbering, -1 outside 0..full_rows-1.
  int full_row_of_ring(int ring) const;
};

// The reference's profiles "kitti" (alias "hdl64"), "durlar", "carla", and
// sensors: "vlp16", "vlp32c", "hdl32", "pandar64", "os1-64", "os1-128" (see
// builtin_profile_names()). rows/cols <= 0 keep the defaults (kitti 64x1024,
// durlar 128x2048, carla 128x2048, Velodynes rows x 1024, pandar64 64x1800,
// os1 rows x 1024). Carla accepts rows 16/32/64/128/256 and cols
// 1024/2048/4096; kitti and durlar only their own cols; the Velodyne/Hesai
// tables any cols; os1 512/1024/2048. Fewer rows that divide the full grid
// give its low-res profile. Throws UsageError naming the allowed values.
SensorProfile builtin_profile(const std::string& name, int rows = 0, int cols = 0);
// "kitti, hdl64, durlar, carla, vlp16, ..." for messages.
std::string builtin_profile_names();

// Custom profile from JSON: {"name", "rows", "cols", "max_range", "min_range",
// "fov_up", "fov_down"} or "elevation_table": [deg...] / "elevation_file": path;
// optional "row_source": "elevation" | "ring" and "ring0": "top" | "bottom".
// An Ouster sensor metadata file (keys beam_altitude_angles, data_format,
// lidar_data_format or beam_intrinsics) gives the Ouster model of that sensor.
// Throws DataError naming the file and the bad field.
SensorProfile load_profile(const std::string& json_path);

// A builtin name or a path to a .json file.
SensorProfile resolve_profile(const std::string& name_or_path, int rows = 0, int cols = 0);

struct OusterMetadata;
// The Ouster model of a sensor from its metadata: rows = pixels_per_column,
// cols = columns_per_frame, elevation = beam altitudes, the pixel shifts, the
// beam origin and sensor-frame z offsets; rows from the ring field (ring 0 =
// top beam, as Ouster numbers them) or, for a whole staggered frame, from the
// point order.
SensorProfile ouster_profile(const OusterMetadata& meta, const std::string& name);

// The embedded DurLAR OS1-128 tables (128 entries each).
const std::vector<float>& durlar_elevation_table();
const std::vector<int>& durlar_pixel_shift();

}  // namespace tulip
