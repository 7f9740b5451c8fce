// The lasers of a spinning LiDAR, for profiles whose range images the
// reference makes by binning points (kitti): the simulator fires these beams
// and projects the points, so the image shows the sensor's real row pattern
// (rows with two rings, rows with none) instead of one ideal ray per pixel.
#pragma once
#include <string>
#include <vector>

#include "lidar/point_cloud.h"
#include "lidar/profile.h"

namespace tulip {

struct Laser {
  float elevation_deg = 0.f;  // beam angle above the horizontal plane
  float z_offset_m = 0.f;     // height of the beam's origin above the sensor frame's origin
  // The laser's intensity calibration: it reports clamp(gain * x + offset, 0, 1)
  // for a return the sensor's average laser reports as x.
  float gain = 1.f, offset = 0.f;
};

struct LaserSensor {
  std::vector<Laser> lasers;  // in the order the sensor's files store rings
  int firings = 0;            // per laser and revolution, evenly spaced in azimuth
  // Beams that end on the ego vehicle or the sensor's mount: per laser, one
  // char per kBlockedBinDeg of azimuth from -180 deg ('#' blocked, '.' free);
  // empty: nothing blocked.
  std::vector<std::string> blocked;
  // Intensity of the average laser: scale * (albedo * (0.5 + 0.5 cos))^gamma,
  // times (falloff_m / range)^2 beyond falloff_m (sim/simulate.cpp).
  float intensity_scale = 0.6f, intensity_gamma = 0.4f, intensity_falloff_m = 20.f;
  bool empty() const { return lasers.empty() || firings <= 0; }
  bool is_blocked(size_t laser, float azimuth_deg) const;
};
constexpr int kBlockedBinDeg = 2;

// KITTI's Velodyne HDL-64E: two blocks of 32 lasers (upper ~+1.9..-8.7 deg
// at ~1/3 deg, origins ~0.20 m up; lower ~-9.0..-25.0 deg at ~1/2 deg,
// ~0.12 m up), ~2000 firings a turn. Measured with fit_lasers() on KITTI
// frames: a property of the sensor (its calibration), the same in every frame.
LaserSensor hdl64e_kitti();

// The sensor a profile is simulated with: kitti -> hdl64e_kitti(); others
// have none (an empty sensor: one ray per pixel).
LaserSensor laser_sensor(const SensorProfile& profile);

// Ring of each point of a cloud stored ring by ring, as KITTI .bin files are:
// a ring turns counter-clockwise from azimuth 0 (straight ahead), so a new one
// starts where the azimuth crosses 0 again after most of a turn (or has turned
// more than a full turn past its first point). Uses cloud.ring when the file
// had one.
std::vector<int> split_rings(const PointCloud& cloud);

// The azimuths where each ring from `first_ring` on returns in fewer than
// `threshold` of its firings, averaged over clouds: for the lowest beams,
// which see the ground a few metres away, only the vehicle itself blocks
// them frame after frame. As LaserSensor::blocked (firings: per ring and turn).
std::vector<std::string> fit_blocked(const std::vector<PointCloud>& clouds, int rings, int firings,
                                     int first_ring, float threshold = 0.5f);
// "a:b c:d ..." (degrees) of a blocked mask, and back.
std::string blocked_intervals(const std::string& mask);
std::string blocked_mask(const std::string& intervals);

// Per ring, gain and offset of the straight line that maps the deciles of
// the intensity of its near returns (< 20 m) pooled over its four neighbour
// rings onto its own (deciles clamped at 0 left out): neighbouring beams see
// the same surfaces, so what differs is the laser. Normalized to mean gain 1
// and mean offset 0 over the rings.
void fit_intensity(const std::vector<PointCloud>& clouds, std::vector<Laser>& lasers);

// Per ring, the least-squares cone z = z_offset + tan(elevation) * |xy| over
// returns beyond min_xy_m (a few iterations dropping outliers), pooled over
// clouds; `rings` entries (zeros for rings without points).
std::vector<Laser> fit_lasers(const std::vector<PointCloud>& clouds, int rings, float min_xy_m = 4.f);

}  // namespace tulip
