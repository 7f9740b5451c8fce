// Sensor profiles: beam geometry + normalization + valid range (SPEC §1).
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

struct SensorProfile {
  std::string name;  // "kitti", "durlar", "carla", or the custom file's name
  BeamModel model = BeamModel::Uniform;
  int rows = 64, cols = 1024;   // this image's size
  int row_stride = 1;           // >1 for a low-res profile: row i is row i*row_stride of the full grid
  int full_rows = 64;           // rows of the full (high-res) beam grid = rows*row_stride
  float max_range = 80.f;       // normalization divisor (m)
  float min_range = 0.f;        // valid interval lower bound (m)
  // project(): ranges above clip_range (when > 0) or below clip_min_range
  // become 0 while the intensity is kept (the reference's order of operations).
  float clip_range = 0.f;
  float clip_min_range = 0.f;
  float valid_min = 0.f;        // kept interval on normalized predictions (SPEC §5)
  float valid_max = 1.f;
  float fov_up_deg = 2.f, fov_down_deg = -24.8f;     // Kitti/Carla/Uniform without table
  std::vector<float> elevation_deg;                  // per full-grid row (Ouster; optional for Uniform)
  std::vector<int> pixel_shift;                      // per full-grid row (Ouster destaggering)
  float beam_azimuth_offset_deg = 0.f;               // Ouster: 4.2285
  float origin_offset_m = 0.f;                       // Ouster: 0.015806 (beam-to-centre distance)
  float sensor_z_m = 0.f;                            // Ouster: 0.03618
  float mc_threshold = 0.03f;                        // MC-dropout λ (SPEC §4)

  // The profile of rows 0, f, 2f, ... of this one (the network's input).
  SensorProfile downsampled(int factor) const;
  // Elevation (degrees) of image row `row` of this profile.
  float elevation_of_row(int row) const;
  // Elevation (degrees) of row `full_row` of the full beam grid.
  float elevation_of_full_row(int full_row) const;
  // Pixel shift of image row `row` (Ouster destaggering; 0 otherwise).
  int shift_of_row(int row) const;
};

// "kitti", "durlar", "carla"; rows/cols <= 0 keep the profile's defaults
// (kitti 64x1024, durlar 128x2048, carla 128x2048). Carla accepts any rows of
// 16/32/64/128/256 and cols of 1024/2048/4096; kitti and durlar only their own.
// Throws UsageError naming the allowed values.
SensorProfile builtin_profile(const std::string& name, int rows = 0, int cols = 0);

// Custom profile from JSON: {"name", "rows", "cols", "max_range", "min_range",
// "fov_up", "fov_down"} or "elevation_table": [deg...] / "elevation_file": path.
// Throws DataError naming the file and the bad field.
SensorProfile load_profile(const std::string& json_path);

// A builtin name or a path to a .json file.
SensorProfile resolve_profile(const std::string& name_or_path, int rows = 0, int cols = 0);

// The embedded DurLAR OS1-128 tables (128 entries each).
const std::vector<float>& durlar_elevation_table();
const std::vector<int>& durlar_pixel_shift();

}  // namespace tulip
