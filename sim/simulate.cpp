#include "sim/simulate.h"

#include <algorithm>
#include <cmath>
#include <thread>

#include "sim/raycast.h"
#include "sim/rng.h"
#include "util/error.h"
#include "util/parallel_for.h"

namespace tulip {
namespace {

enum Salt : uint64_t {
  kRay = 1, kNoise, kDrop, kGraze, kMaterial, kIntensity, kPitch, kRoll, kWeak, kPhase, kRelief, kMix
};

struct Pose {
  float R[3][3];
  float t[3];
};

// world = Rx(roll) Ry(pitch) Rz(yaw) sensor + position.
Pose pose_of(const SensorPose& s, float dpitch, float droll) {
  float cy = std::cos(s.yaw), sy = std::sin(s.yaw);
  float cp = std::cos(s.pitch + dpitch), sp = std::sin(s.pitch + dpitch);
  float cr = std::cos(s.roll + droll), sr = std::sin(s.roll + droll);
  const float Rz[3][3] = {{cy, -sy, 0}, {sy, cy, 0}, {0, 0, 1}};
  const float Ry[3][3] = {{cp, 0, sp}, {0, 1, 0}, {-sp, 0, cp}};
  const float Rx[3][3] = {{1, 0, 0}, {0, cr, -sr}, {0, sr, cr}};
  float A[3][3] = {};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) A[i][j] += Ry[i][k] * Rz[k][j];
  Pose p{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) p.R[i][j] += Rx[i][k] * A[k][j];
  p.t[0] = s.x, p.t[1] = s.y, p.t[2] = s.z;
  return p;
}

void apply(const Pose& p, const float v[3], float out[3], bool translate) {
  for (int i = 0; i < 3; ++i)
    out[i] = p.R[i][0] * v[0] + p.R[i][1] * v[1] + p.R[i][2] * v[2] + (translate ? p.t[i] : 0.f);
}

// A surface the sensor detected: range along the beam and what the
// intensity depends on.
struct Echo {
  float range = 0.f, albedo = 0.f, cos_inc = 0.f;
  Material material = Material::Terrain;
};

// What the sensor reports for one beam o + t d: false when it gives no
// return (nothing in range, or one of the dropouts). `index` keys the
// per-beam random draws.
bool cast_beam(const Scene& scene, const float o[3], const float d[3], float range_offset, const SimConfig& c,
               uint64_t seed, uint64_t index, float max_range, TraceScratch& scratch, Echo& echo) {
  const float sigma0 = std::max(0.f, c.range_noise_m), growth = std::max(0.f, c.range_noise_per_m);
  Hit hit;
  const float t_max = max_range - range_offset + 4.f * (sigma0 + growth * max_range) + 0.01f;
  if (!trace(scene, o, d, t_max, hash3(seed, index, kRay), scratch, hit)) return false;
  float r = hit.t + range_offset;
  const float sigma = sigma0 + growth * r;
  if (sigma > 0.f) r += sigma * fast_normal(hash3(seed, index, kNoise));
  const float cos_inc = std::fabs(hit.normal[0] * d[0] + hit.normal[1] * d[1] + hit.normal[2] * d[2]);
  if (r > max_range || r < c.min_range) return false;
  if (c.dropout_random > 0.f && unit_float(hash3(seed, index, kDrop)) < c.dropout_random) return false;
  if (c.dropout_grazing > 0.f && c.grazing_cos > 0.f && cos_inc < c.grazing_cos &&
      unit_float(hash3(seed, index, kGraze)) < c.dropout_grazing * (1.f - cos_inc / c.grazing_cos))
    return false;
  if (c.weak_return > 0.f) {  // dark, far, oblique surfaces send too little light back
    const float power = hit.reflectivity * cos_inc * (2500.f / (r * r));
    if (power < 20.f * c.weak_return && unit_float(hash3(seed, index, kWeak)) < std::exp(-power / c.weak_return))
      return false;
  }
  const MaterialInfo& m = material_info(hit.material);
  if (c.material_dropout && m.dropout > 0.f && unit_float(hash3(seed, index, kMaterial)) < m.dropout) return false;
  // Relief moves the echo along the beam by h / cos; less at grazing, where the footprint averages it.
  if (c.surface_relief && m.relief_m > 0.f)
    r += m.relief_m * fast_normal(hash3(seed, index, kRelief)) / std::max(cos_inc, 0.2f);
  echo.range = r, echo.albedo = hit.reflectivity, echo.cos_inc = cos_inc, echo.material = hit.material;
  return true;
}

float intensity_noise(const SimConfig& c, uint64_t seed, uint64_t index) {
  return c.intensity_noise > 0.f ? c.intensity_noise * fast_normal(hash3(seed, index, kIntensity)) : 0.f;
}

// Ideal pixel rays: Lambertian with a floor (surface roughness) and a slow
// fall with range; retro-reflectors ignore the angle.
float pixel_intensity(const Echo& e, float noise) {
  const float shade = e.material == Material::Reflector ? 1.f : 0.2f + 0.8f * e.cos_inc;
  return std::clamp(e.albedo * shade / (1.f + e.range / 150.f) + noise, 0.f, 1.f);
}

// A laser sensor's reading: compressive in the echo's strength (albedo and
// a weak dependence on incidence: rough surfaces scatter back), range
// compensated out to falloff_m, then falling as 1/r^2; retro-reflectors
// saturate. Then the laser's own calibration line.
float laser_intensity(const LaserSensor& s, const Laser& l, const Echo& e, float noise) {
  float x = e.material == Material::Reflector
                ? 1.f
                : s.intensity_scale * std::pow(e.albedo * (0.5f + 0.5f * e.cos_inc), s.intensity_gamma);
  if (e.range > s.intensity_falloff_m) x *= (s.intensity_falloff_m / e.range) * (s.intensity_falloff_m / e.range);
  return std::clamp(l.gain * x + l.offset + noise, 0.f, 1.f);
}

void scan_pixels(const Scene& scene, const RayTable& beams, const SimConfig& c, uint64_t seed, const Pose& pose,
                 float max_range, size_t begin, size_t end, RangeImage& out) {
  TraceScratch scratch;
  for (size_t i = begin; i < end; ++i) {
    const BeamRay& br = beams.rays[i];
    float o[3], d[3];
    apply(pose, br.origin, o, true);
    apply(pose, br.direction, d, false);
    Echo e;
    if (!cast_beam(scene, o, d, br.range_offset, c, seed, i, max_range, scratch, e)) continue;
    out.range[i] = e.range;
    out.intensity[i] = pixel_intensity(e, intensity_noise(c, seed, i));
  }
}

// Runs job(begin, end) over [0, n) in `threads` contiguous chunks.
template <class Job>
void parallel_chunks(size_t n, int threads, Job job) {
  const size_t parts = size_t(resolve_threads(threads));
  const size_t chunk = (n + parts - 1) / parts;
  if (parts == 1 || n < 2) return job(size_t(0), n);
  parallel_for_each(parts, int(parts), [&](size_t k) {
    const size_t b = k * chunk, e = std::min(n, b + chunk);
    if (b < e) job(b, e);
  });
}

Pose scan_pose(const Scene& scene, const SimConfig& c, uint64_t seed) {
  const float jitter = c.pitch_roll_jitter_deg * 3.14159265f / 180.f;
  return pose_of(scene.sensor, jitter * normal_from_hash(hash3(seed, 0, kPitch)),
                 jitter * normal_from_hash(hash3(seed, 0, kRoll)));
}

float max_range_of(const RayTable& beams, const SimConfig& c) {
  return c.max_range > 0.f ? c.max_range : beams.profile.max_range;
}

// One return per laser and firing (range 0: none), laser-major.
struct Firings {
  std::vector<float> range, intensity;
  std::vector<float> cos_az, sin_az, azimuth_deg;  // per firing, azimuth in (-180, 180]
  std::vector<float> cos_el, sin_el;  // per laser
};

// A beam whose footprint straddles a depth edge between two firings of one
// laser (one of the two, at random) gets the echoes of both surfaces; when
// they are closer than the pulse can separate, the sensor reports one range
// between them, weighted by how much of the footprint each covers.
void mix_edges(Firings& f, size_t lasers, size_t N, const SimConfig& c, uint64_t seed) {
  constexpr float kMinJump = 0.3f, kMaxJump = 5.f;  // m
  if (c.edge_mixing <= 0.f) return;
  const std::vector<float> r = f.range;
  for (size_t k = 0; k < lasers; ++k)
    for (size_t j = 0; j < N; ++j) {
      const size_t a = k * N + j, b = k * N + (j + 1) % N;
      const float jump = std::fabs(r[a] - r[b]);
      if (!(r[a] > 0.f && r[b] > 0.f) || jump < kMinJump || jump > kMaxJump) continue;
      const uint64_t h = hash3(seed, a, kMix);
      if (unit_float(h) >= c.edge_mixing) continue;
      const float w = unit_float(mix64(h));  // share of the footprint on firing a's surface
      f.range[(h >> 20) & 1 ? a : b] = w * r[a] + (1.f - w) * r[b];
    }
}

// Laser k's firing j: from (0, 0, z_offset) at elevation e and azimuth
// (j + phase) * 360 / firings, where the phase of the encoder at the scan's
// start changes from scan to scan.
Firings fire_lasers(const Scene& scene, const RayTable& beams, const SimConfig& c, uint64_t seed) {
  const LaserSensor& ls = beams.lasers;
  const size_t L = ls.lasers.size(), N = size_t(ls.firings);
  Firings f;
  f.range.assign(L * N, 0.f), f.intensity.assign(L * N, 0.f);
  const float phase = unit_float(hash3(seed, 0, kPhase)), step = 6.2831853f / float(N);
  for (size_t j = 0; j < N; ++j) {
    const float a = (float(j) + phase) * step;
    f.cos_az.push_back(std::cos(a)), f.sin_az.push_back(std::sin(a));
    f.azimuth_deg.push_back(std::atan2(f.sin_az.back(), f.cos_az.back()) * 57.29578f);
  }
  for (const Laser& l : ls.lasers)
    f.cos_el.push_back(std::cos(l.elevation_deg * 0.017453293f)), f.sin_el.push_back(std::sin(l.elevation_deg * 0.017453293f));
  const Pose pose = scan_pose(scene, c, seed);
  const float max_range = max_range_of(beams, c);
  parallel_chunks(L * N, c.threads, [&](size_t begin, size_t end) {
    TraceScratch scratch;
    for (size_t i = begin; i < end; ++i) {
      const size_t k = i / N, j = i % N;
      const float origin[3] = {0.f, 0.f, ls.lasers[k].z_offset_m};
      const float dir[3] = {f.cos_el[k] * f.cos_az[j], f.cos_el[k] * f.sin_az[j], f.sin_el[k]};
      if (c.ego_occlusion && ls.is_blocked(k, f.azimuth_deg[j])) continue;
      float o[3], d[3];
      apply(pose, origin, o, true);
      apply(pose, dir, d, false);
      Echo e;
      if (!cast_beam(scene, o, d, 0.f, c, seed, i, max_range, scratch, e)) continue;
      f.range[i] = e.range;
      f.intensity[i] = laser_intensity(ls, ls.lasers[k], e, intensity_noise(c, seed, i));
    }
  });
  mix_edges(f, L, N, c, seed);
  return f;
}

}  // namespace

SimConfig SimConfig::noise_free() {
  SimConfig c;
  c.range_noise_m = 0.f;
  c.range_noise_per_m = 0.f;
  c.dropout_random = 0.f;
  c.dropout_grazing = 0.f;
  c.weak_return = 0.f;
  c.material_dropout = false;
  c.surface_relief = false;
  c.edge_mixing = 0.f;
  c.intensity_noise = 0.f;
  c.pitch_roll_jitter_deg = 0.f;
  return c;
}

RayTable make_ray_table(const SensorProfile& profile) {
  if (profile.rows <= 0 || profile.cols <= 0) throw UsageError("profile " + profile.name + ": empty image size");
  // beam_ray() looks its table up per call; unprojecting two constant images
  // gives every pixel's ray at once: p(r) = origin + (r - offset) direction.
  // The intensity channel carries the pixel index through Ouster's reordering.
  const size_t n = size_t(profile.rows) * profile.cols;
  const float offset = beam_ray(profile, 0, 0).range_offset;
  RangeImage one(profile.rows, profile.cols), two(profile.rows, profile.cols);
  for (size_t i = 0; i < n; ++i) one.range[i] = 1.f + offset, two.range[i] = 2.f + offset, one.intensity[i] = float(i);
  const PointCloud a = unproject(one, profile), b = unproject(two, profile);
  RayTable t;
  t.profile = profile;
  t.lasers = laser_sensor(profile);
  t.rays.resize(n);
  for (size_t k = 0; k < n; ++k) {
    const Point &p1 = a.points[k], &p2 = b.points[k];
    BeamRay& r = t.rays[size_t(p1.intensity)];
    r.direction[0] = p2.x - p1.x, r.direction[1] = p2.y - p1.y, r.direction[2] = p2.z - p1.z;
    float len = std::sqrt(r.direction[0] * r.direction[0] + r.direction[1] * r.direction[1] + r.direction[2] * r.direction[2]);
    for (int c = 0; c < 3; ++c) r.direction[c] /= len;
    r.origin[0] = p1.x - r.direction[0], r.origin[1] = p1.y - r.direction[1], r.origin[2] = p1.z - r.direction[2];
    r.range_offset = offset;
  }
  return t;
}

bool uses_lasers(const RayTable& beams, const SimConfig& c) { return c.laser_beams && !beams.lasers.empty(); }

PointCloud simulate_points(const Scene& scene, const RayTable& beams, const SimConfig& c, uint64_t seed) {
  PointCloud cloud;
  if (!uses_lasers(beams, c)) return cloud;
  const Firings f = fire_lasers(scene, beams, c, seed);
  const size_t N = size_t(beams.lasers.firings);
  cloud.points.reserve(f.range.size());
  for (size_t i = 0; i < f.range.size(); ++i) {
    const float r = f.range[i];
    if (!(r > 0.f)) continue;
    const size_t k = i / N, j = i % N;
    cloud.points.push_back({r * f.cos_el[k] * f.cos_az[j], r * f.cos_el[k] * f.sin_az[j],
                            beams.lasers.lasers[k].z_offset_m + r * f.sin_el[k], f.intensity[i]});
  }
  return cloud;
}

RangeImage simulate_scan(const Scene& scene, const RayTable& beams, const SimConfig& c, uint64_t seed) {
  const SensorProfile& p = beams.profile;
  if (uses_lasers(beams, c)) return project(simulate_points(scene, beams, c, seed), p);
  RangeImage out(p.rows, p.cols);
  const Pose pose = scan_pose(scene, c, seed);
  const float max_range = max_range_of(beams, c);
  parallel_chunks(out.size(), c.threads, [&](size_t b, size_t e) {
    scan_pixels(scene, beams, c, seed, pose, max_range, b, e, out);
  });
  return out;
}

RangeImage simulate_scan(const Scene& scene, const SensorProfile& profile, const SimConfig& c, uint64_t seed) {
  return simulate_scan(scene, make_ray_table(profile), c, seed);
}

PointCloud scan_points(const RangeImage& image, const SensorProfile& profile) {
  PointCloud cloud = unproject(image, profile);
  if (profile.model == BeamModel::Ouster) return cloud;  // index-ordered: every pixel, as the raw files
  PointCloud returns;
  returns.points.reserve(cloud.size());
  for (const Point& q : cloud.points)
    if (q.x != 0.f || q.y != 0.f || q.z != 0.f) returns.points.push_back(q);
  return returns;
}

}  // namespace tulip
