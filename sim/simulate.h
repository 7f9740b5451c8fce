// The simulated sensor, cast into a Scene with the effects of a real scanner:
// for profiles with a laser sensor (sim/lasers.h: kitti) its lasers' beams,
// whose points are projected into the image as the reference projects real
// scans; for the others one ray per pixel along lidar's beam_ray.
#pragma once
#include <cstdint>
#include <vector>

#include "lidar/point_cloud.h"
#include "lidar/profile.h"
#include "lidar/projection.h"
#include "sim/lasers.h"
#include "sim/scene.h"

namespace tulip {

// Every effect has an off switch (0 / false); noise_free() turns all off.
// The sensor's geometry (laser_beams, ego_occlusion) is no effect: it stays.
struct SimConfig {
  float max_range = 0.f;          // m; 0 = the profile's max_range. Farther surfaces give no return
  float min_range = 1.f;          // m; nearer returns are lost (blind zone)
  float range_noise_m = 0.007f;       // Gaussian range noise, sigma (m) near the sensor...
  float range_noise_per_m = 0.0008f;  // ...growing by this per metre of range (weaker echoes)
  float dropout_random = 0.02f;   // chance any beam is lost
  float dropout_grazing = 0.7f;   // chance a beam is lost at fully grazing incidence...
  float grazing_cos = 0.05f;      // ...falling linearly to 0 at this |cos(incidence)|
  float weak_return = 0.002f;     // echo power (albedo * cos * (50 m / r)^2) at which 1/e of beams still return
  bool material_dropout = true;   // glass and dark paint lose beams (material table)
  bool surface_relief = true;     // small-scale relief of grass, soil, bark (material table) roughens ranges
  float intensity_noise = 0.03f;  // Gaussian noise on intensity (0..1 scale)
  float pitch_roll_jitter_deg = 0.3f;  // per-scan sensor tilt jitter, sigma
  bool laser_beams = true;        // fire the profile's laser sensor when it has one; false: ideal pixel rays
  float edge_mixing = 0.5f;       // lasers: chance a beam straddling a depth edge (0.3-5 m) reports a range between
  bool ego_occlusion = true;      // lasers: beams the sensor's vehicle and mount block give no return
  int threads = 0;                // 0 = hardware concurrency

  static SimConfig noise_free();  // CARLA-like: exact ranges, no dropouts, relief, mixing or jitter
};

// Per-pixel rays of a profile, computed once (beam_ray is not free), and its laser sensor.
struct RayTable {
  SensorProfile profile;
  std::vector<BeamRay> rays;  // rows*cols, row-major
  LaserSensor lasers;         // laser_sensor(profile); empty for pixel-ray profiles
};
RayTable make_ray_table(const SensorProfile& profile);

// The range image (metres, 0 = no return) and intensity of one scan. Same
// scene, config and seed give the same bytes, whatever the thread count.
RangeImage simulate_scan(const Scene& scene, const RayTable& beams, const SimConfig& config, uint64_t seed);
RangeImage simulate_scan(const Scene& scene, const SensorProfile& profile, const SimConfig& config, uint64_t seed);

// True when simulate_scan fires `beams.lasers` (and projects their points).
bool uses_lasers(const RayTable& beams, const SimConfig& config);

// The returned points of the lasers in the sensor frame, ring by ring (each
// turning counter-clockwise from straight ahead), as a KITTI .bin file stores
// them; simulate_scan's image is project() of these. Empty when !uses_lasers.
PointCloud simulate_points(const Scene& scene, const RayTable& beams, const SimConfig& config, uint64_t seed);

// The returned points of a scan image in the sensor frame: lidar's unproject, less
// the empty pixels, except for index-ordered (Ouster) profiles, whose files
// keep every pixel in the sensor's staggered order (zeros at the origin).
// Note kitti: project() of these points puts each one column to the right,
// the reference's j+1 quirk (see tests/lidar).
PointCloud scan_points(const RangeImage& image, const SensorProfile& profile);

}  // namespace tulip
