#include "sim/simulate.h"

#include <algorithm>
#include <cmath>
#include <thread>

#include "sim/raycast.h"
#include "sim/rng.h"
#include "util/error.h"

namespace tulip {
namespace {

enum Salt : uint64_t { kRay = 1, kNoise, kDrop, kGraze, kMaterial, kIntensity, kPitch, kRoll, kWeak };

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

void scan_rows(const Scene& scene, const RayTable& beams, const SimConfig& c, uint64_t seed, const Pose& pose,
               float max_range, size_t begin, size_t end, RangeImage& out) {
  TraceScratch scratch;
  float sigma = std::max(0.f, c.range_noise_m);
  for (size_t i = begin; i < end; ++i) {
    const BeamRay& br = beams.rays[i];
    float o[3], d[3];
    apply(pose, br.origin, o, true);
    apply(pose, br.direction, d, false);
    Hit hit;
    float t_max = max_range - br.range_offset + 4.f * sigma + 0.01f;
    if (!trace(scene, o, d, t_max, hash3(seed, i, kRay), scratch, hit)) continue;
    float r = hit.t + br.range_offset;
    if (sigma > 0.f) r += sigma * normal_from_hash(hash3(seed, i, kNoise));
    float cos_inc = std::fabs(hit.normal[0] * d[0] + hit.normal[1] * d[1] + hit.normal[2] * d[2]);
    if (r > max_range || r < c.min_range) continue;
    if (c.dropout_random > 0.f && unit_float(hash3(seed, i, kDrop)) < c.dropout_random) continue;
    if (c.dropout_grazing > 0.f && c.grazing_cos > 0.f && cos_inc < c.grazing_cos &&
        unit_float(hash3(seed, i, kGraze)) < c.dropout_grazing * (1.f - cos_inc / c.grazing_cos))
      continue;
    if (c.weak_return > 0.f) {  // dark, far, oblique surfaces send too little light back
      float power = hit.reflectivity * cos_inc * (2500.f / (r * r));
      if (unit_float(hash3(seed, i, kWeak)) < std::exp(-power / c.weak_return)) continue;
    }
    const MaterialInfo& m = material_info(hit.material);
    if (c.material_dropout && m.dropout > 0.f && unit_float(hash3(seed, i, kMaterial)) < m.dropout) continue;
    // Lambertian with a floor (surface roughness); retro-reflectors ignore the angle.
    float shade = hit.material == Material::Reflector ? 1.f : 0.2f + 0.8f * cos_inc;
    float inten = hit.reflectivity * shade / (1.f + r / 150.f);
    if (c.intensity_noise > 0.f) inten += c.intensity_noise * normal_from_hash(hash3(seed, i, kIntensity));
    out.range[i] = r;
    out.intensity[i] = std::clamp(inten, 0.f, 1.f);
  }
}

}  // namespace

SimConfig SimConfig::noise_free() {
  SimConfig c;
  c.range_noise_m = 0.f;
  c.dropout_random = 0.f;
  c.dropout_grazing = 0.f;
  c.weak_return = 0.f;
  c.material_dropout = false;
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

RangeImage simulate_scan(const Scene& scene, const RayTable& beams, const SimConfig& c, uint64_t seed) {
  const SensorProfile& p = beams.profile;
  RangeImage out(p.rows, p.cols);
  float max_range = c.max_range > 0.f ? c.max_range : p.max_range;
  float jitter = c.pitch_roll_jitter_deg * 3.14159265f / 180.f;
  Pose pose = pose_of(scene.sensor, jitter * normal_from_hash(hash3(seed, 0, kPitch)),
                      jitter * normal_from_hash(hash3(seed, 0, kRoll)));
  int threads = c.threads > 0 ? c.threads : int(std::max(1u, std::thread::hardware_concurrency()));
  size_t n = out.size(), chunk = (n + size_t(threads) - 1) / size_t(threads);
  if (threads == 1) {
    scan_rows(scene, beams, c, seed, pose, max_range, 0, n, out);
    return out;
  }
  std::vector<std::thread> pool;
  for (int k = 0; k < threads; ++k) {
    size_t b = size_t(k) * chunk, e = std::min(n, b + chunk);
    if (b < e) pool.emplace_back(scan_rows, std::cref(scene), std::cref(beams), std::cref(c), seed, std::cref(pose),
                                 max_range, b, e, std::ref(out));
  }
  for (auto& t : pool) t.join();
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
