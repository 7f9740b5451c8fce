#include "sim/raycast.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "sim/rng.h"

namespace tulip {
namespace {

constexpr float kEps = 1e-4f;
constexpr float kInf = std::numeric_limits<float>::infinity();

void set_hit(Hit& hit, float t, float nx, float ny, float nz, Material m, float refl) {
  hit.t = t;
  hit.normal[0] = nx, hit.normal[1] = ny, hit.normal[2] = nz;
  hit.material = m;
  hit.reflectivity = refl;
}

// Slab test in a box's local frame; returns entry/exit t and the axes.
bool slabs(const float lo[3], const float ld[3], const float lmin[3], const float lmax[3], float& t_in, int& ax_in,
           float& t_out, int& ax_out) {
  t_in = -kInf, t_out = kInf, ax_in = ax_out = 0;
  for (int a = 0; a < 3; ++a) {
    if (std::fabs(ld[a]) < 1e-12f) {
      if (lo[a] < lmin[a] || lo[a] > lmax[a]) return false;
      continue;
    }
    float inv = 1.f / ld[a];
    float t1 = (lmin[a] - lo[a]) * inv, t2 = (lmax[a] - lo[a]) * inv;
    if (t1 > t2) std::swap(t1, t2);
    if (t1 > t_in) t_in = t1, ax_in = a;
    if (t2 < t_out) t_out = t2, ax_out = a;
  }
  return t_in <= t_out;
}

// A beam entering a facade through a window or door opening ends on the
// recess's back (glass/door) or on one of its reveals.
bool facade_recess(const Facade& f, const Prim& p, const float lo[3], const float ld[3], float t_face, float& t_hit,
                   int& axis, Material& m) {
  float u = lo[0] + t_face * ld[0];
  float z = p.c[2] + lo[2] + t_face * ld[2];  // world z
  float from_left = u + p.h[0] - f.u_offset;
  int bay = int(std::floor(from_left / f.u_spacing));
  float uc = -p.h[0] + f.u_offset + (bay + 0.5f) * f.u_spacing;
  float hw = 0.5f * f.u_width;
  if (std::fabs(u - uc) > hw || uc - hw < -p.h[0] || uc + hw > p.h[0]) return false;
  float z0, z1;
  bool door = f.door_every > 0 && bay >= 0 && bay % f.door_every == 0 && z < f.ground_z + 2.2f;
  if (door) {
    z0 = f.ground_z, z1 = f.ground_z + 2.2f;
    m = Material::Door;
  } else {
    int floor_i = int(std::floor((z - f.z_base) / f.z_spacing));
    if (floor_i < 0) return false;
    z0 = f.z_base + floor_i * f.z_spacing, z1 = z0 + f.z_height;
    bool door_bay = f.door_every > 0 && bay >= 0 && bay % f.door_every == 0;
    if (z > z1 || z1 > p.c[2] + p.h[2] - 0.4f || (door_bay && z0 < f.ground_z + 2.4f)) return false;
    m = Material::Glass;
  }
  float bmin[3] = {uc - hw, -p.h[1], z0 - p.c[2]}, bmax[3] = {uc + hw, -p.h[1] + f.depth, z1 - p.c[2]};
  float t_in, t_out;
  int ax_in;
  if (!slabs(lo, ld, bmin, bmax, t_in, ax_in, t_out, axis)) return false;
  t_hit = t_out;
  if (axis != 1) m = Material::Wall;  // a reveal
  return true;
}

bool hit_box(const Scene& s, const Prim& p, const float o[3], const float d[3], uint64_t key, Hit& hit) {
  float dx = o[0] - p.c[0], dy = o[1] - p.c[1];
  float lo[3] = {p.cos_yaw * dx + p.sin_yaw * dy, -p.sin_yaw * dx + p.cos_yaw * dy, o[2] - p.c[2]};
  float ld[3] = {p.cos_yaw * d[0] + p.sin_yaw * d[1], -p.sin_yaw * d[0] + p.cos_yaw * d[1], d[2]};
  float lmin[3] = {-p.h[0], -p.h[1], -p.h[2]};
  float t_in, t_out;
  int ax_in, ax_out;
  if (!slabs(lo, ld, lmin, p.h, t_in, ax_in, t_out, ax_out)) return false;
  if (t_in <= kEps || t_in >= hit.t) return false;
  if (p.porosity > 0.f && unit_float(key) < p.porosity) return false;
  int axis = ax_in;
  float t = t_in;
  Material m = p.material;
  float refl = p.reflectivity;
  if (p.facade >= 0 && ax_in == 1 && ld[1] > 0.f) {
    float t_r;
    int ax_r;
    Material m_r;
    if (facade_recess(s.facades[size_t(p.facade)], p, lo, ld, t_in, t_r, ax_r, m_r)) {
      if (t_r >= hit.t) return false;
      t = t_r, axis = ax_r, m = m_r;
      if (m != Material::Wall) refl = material_info(m).reflectivity;
    }
  }
  float ln[3] = {0, 0, 0};
  ln[axis] = ld[axis] > 0.f ? -1.f : 1.f;
  set_hit(hit, t, p.cos_yaw * ln[0] - p.sin_yaw * ln[1], p.sin_yaw * ln[0] + p.cos_yaw * ln[1], ln[2], m, refl);
  return true;
}

bool hit_cylinder(const Prim& p, const float o[3], const float d[3], Hit& hit) {
  float ox = o[0] - p.c[0], oy = o[1] - p.c[1], r = p.h[0];
  float zb = p.c[2] - p.h[2], zt = p.c[2] + p.h[2];
  float a = d[0] * d[0] + d[1] * d[1];
  if (a > 1e-12f) {
    float b = ox * d[0] + oy * d[1], cc = ox * ox + oy * oy - r * r;
    float disc = b * b - a * cc;
    if (disc < 0.f) return false;
    float t1 = (-b - std::sqrt(disc)) / a;
    if (t1 > kEps && t1 < hit.t) {
      float z = o[2] + t1 * d[2];
      if (z >= zb && z <= zt) {
        set_hit(hit, t1, (ox + t1 * d[0]) / r, (oy + t1 * d[1]) / r, 0.f, p.material, p.reflectivity);
        return true;
      }
    }
  }
  if (std::fabs(d[2]) < 1e-12f) return false;
  float zc = d[2] < 0.f ? zt : zb;  // the cap facing the ray
  float t = (zc - o[2]) / d[2];
  if (t <= kEps || t >= hit.t) return false;
  float px = ox + t * d[0], py = oy + t * d[1];
  if (px * px + py * py > r * r) return false;
  set_hit(hit, t, 0.f, 0.f, d[2] < 0.f ? 1.f : -1.f, p.material, p.reflectivity);
  return true;
}

// Porous ellipsoids (tree crowns, bushes): a beam either passes or stops at a
// random depth in the front half, as leaves at different depths do.
bool hit_ellipsoid(const Prim& p, const float o[3], const float d[3], uint64_t key, Hit& hit) {
  float q[3], v[3];
  for (int a = 0; a < 3; ++a) q[a] = (o[a] - p.c[a]) / p.h[a], v[a] = d[a] / p.h[a];
  float a2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
  float b = q[0] * v[0] + q[1] * v[1] + q[2] * v[2];
  float cc = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] - 1.f;
  float disc = b * b - a2 * cc;
  if (disc < 0.f) return false;
  float sq = std::sqrt(disc);
  float t1 = (-b - sq) / a2, t2 = (-b + sq) / a2;
  if (t2 <= kEps) return false;
  float t = std::max(t1, kEps);
  if (p.porosity > 0.f) {
    if (unit_float(key) < p.porosity) return false;
    t += 0.5f * (t2 - t) * unit_float(mix64(key));
  }
  if (t >= hit.t) return false;
  float n[3], len = 0.f;
  for (int a = 0; a < 3; ++a) n[a] = (q[a] + t * v[a]) / p.h[a], len += n[a] * n[a];
  len = 1.f / std::sqrt(std::max(len, 1e-20f));
  set_hit(hit, t, n[0] * len, n[1] * len, n[2] * len, p.material, p.reflectivity);
  return true;
}

// sin and cos to ~1e-3 (the ground waves are defined by this function; exact
// trigonometry per Newton step was most of the ray casting time).
inline void fast_sincos(float x, float& sn, float& cs) {
  constexpr float kTwoPi = 6.2831853f, kInvTwoPi = 0.15915494f, kPi = 3.14159265f;
  auto sine = [&](float a) {  // a in [-pi, pi]
    float y = (4.f / kPi) * a - (4.f / (kPi * kPi)) * a * std::fabs(a);
    return 0.225f * (y * std::fabs(y) - y) + y;
  };
  x -= kTwoPi * std::nearbyint(x * kInvTwoPi);
  sn = sine(x);
  float xc = x + 0.5f * kPi;
  cs = sine(xc > kPi ? xc - kTwoPi : xc);
}

void ground_gradient(const Ground& g, float x, float y, float& h, float& gx, float& gy) {
  h = g.z0 + g.slope_x * x + g.slope_y * y, gx = g.slope_x, gy = g.slope_y;
  for (const auto& w : g.waves) {
    float sn, cs;
    fast_sincos(w.kx * x + w.ky * y + w.phase, sn, cs);
    h += w.amplitude * sn;
    gx += w.amplitude * cs * w.kx, gy += w.amplitude * cs * w.ky;
  }
}

// The ray's hit with surface height + level: Newton from t, or from the
// plane's hit when t <= 0. gx, gy: the surface gradient at the last step.
bool solve_surface(const Ground& g, const float o[3], const float d[3], float level, float& t, float& gx, float& gy) {
  gx = g.slope_x, gy = g.slope_y;
  const float denom = d[2] - g.slope_x * d[0] - g.slope_y * d[1];
  if (denom > -1e-6f) return false;
  if (!(t > 0.f)) t = (g.z0 + level + g.slope_x * o[0] + g.slope_y * o[1] - o[2]) / denom;
  float curvature = 0.f;  // bounds the waves' second derivative along the ray
  for (const auto& w : g.waves) curvature += std::fabs(w.amplitude) * (w.kx * w.kx + w.ky * w.ky);
  for (int it = 0; it < 4 && !g.waves.empty(); ++it) {
    float h;
    ground_gradient(g, o[0] + t * d[0], o[1] + t * d[1], h, gx, gy);
    const float f = o[2] + t * d[2] - h - level, fp = d[2] - gx * d[0] - gy * d[1];
    if (std::fabs(f) < 1e-3f || fp > -1e-6f) break;  // converged well below the range noise
    const float step = f / fp;
    t -= step;
    // Newton's error after this step is below K step^2 / (2 |f'|): stop when that is too.
    if (0.5f * curvature * step * step < -1e-3f * fp) break;
  }
  return t > kEps;
}

// Signed distance from (x, y) to the road area: < 0 inside (by the depth), > 0 outside.
float road_distance(const Ground& g, float x, float y) {
  float best = 1e30f;
  for (const auto& r : g.roads) {
    const float dx = std::max(r.x0 - x, x - r.x1), dy = std::max(r.y0 - y, y - r.y1);
    const float ox = std::max(dx, 0.f), oy = std::max(dy, 0.f);
    const float d = dx <= 0.f && dy <= 0.f ? std::max(dx, dy) : std::sqrt(ox * ox + oy * oy);
    best = std::min(best, d);
  }
  return best;
}

// Where the ray crosses the raised level, by the flat plane's estimate
// widened by how far waves of total `amplitude` can move it: 1 off the road,
// -1 inside it, 0 near an edge or not at all.
int raised_crossing_side(const Ground& g, const float o[3], const float d[3], float amplitude) {
  const float denom = d[2] - g.slope_x * d[0] - g.slope_y * d[1];
  if (denom > -1e-6f) return 0;
  const float t = (g.z0 + g.curb_height + g.slope_x * o[0] + g.slope_y * o[1] - o[2]) / denom;
  if (!(t > kEps)) return 0;
  const float margin = 0.1f + 2.f * amplitude / -denom;
  const float dist = road_distance(g, o[0] + t * d[0], o[1] + t * d[1]);
  return dist > margin ? 1 : dist < -margin ? -1 : 0;
}

Material raised_material(const Ground& g, float x, float y) {
  for (const auto& r : g.roads) {
    float dx = std::max({r.x0 - x, 0.f, x - r.x1}), dy = std::max({r.y0 - y, 0.f, y - r.y1});
    if (dx * dx + dy * dy < g.sidewalk_width * g.sidewalk_width) return Material::Concrete;
  }
  return Material::Terrain;
}

}  // namespace

float ground_height(const Ground& g, float x, float y) {
  float h, gx, gy;
  ground_gradient(g, x, y, h, gx, gy);
  return on_road(g, x, y) ? h : h + g.curb_height;
}

bool on_road(const Ground& g, float x, float y) {
  for (const auto& r : g.roads)
    if (x >= r.x0 && x <= r.x1 && y >= r.y0 && y <= r.y1) return true;
  return false;
}

namespace {

// The nearest ground surface met so far.
struct GroundHit {
  float t;
  bool found = false;
  float nx = 0, ny = 0, nz = 1;
  Material m = Material::Terrain;
};

// Curb faces: where the ray leaves a road rectangle below the raised level;
// none when it stays above their tops until its nearest hit.
void hit_curb_faces(const Ground& g, const float o[3], const float d[3], float amplitude, GroundHit& h) {
  const float denom = d[2] - g.slope_x * d[0] - g.slope_y * d[1];
  const float above = g.z0 + g.slope_x * o[0] + g.slope_y * o[1] + g.curb_height + amplitude - o[2];
  const bool reachable = above >= 0.f || (denom < 0.f && above / denom < h.t);
  if (!reachable) return;
  for (const auto& r : g.roads) {
    const float planes[4] = {r.x0, r.x1, r.y0, r.y1};
    for (int k = 0; k < 4; ++k) {
      int a = k / 2;
      if (std::fabs(d[a]) < 1e-9f || !std::isfinite(planes[k])) continue;
      float t = (planes[k] - o[a]) / d[a];
      if (t <= kEps || t >= h.t) continue;
      float x = o[0] + t * d[0], y = o[1] + t * d[1], e = 0.02f;
      const float z_plane = g.z0 + g.slope_x * x + g.slope_y * y, z_ray = o[2] + t * d[2];
      if (z_ray > z_plane + g.curb_height + amplitude || z_ray < z_plane - amplitude - 0.05f) continue;
      if (!on_road(g, x - e * d[0], y - e * d[1]) || on_road(g, x + e * d[0], y + e * d[1])) continue;
      float hz, gx, gy;
      ground_gradient(g, x, y, hz, gx, gy);
      float z = o[2] + t * d[2];
      if (z > hz + g.curb_height || z < hz - 0.05f) continue;
      h.t = t, h.found = true, h.m = Material::Concrete;
      h.nx = a == 0 ? (d[0] > 0 ? -1.f : 1.f) : 0.f;
      h.ny = a == 1 ? (d[1] > 0 ? -1.f : 1.f) : 0.f;
      h.nz = 0.f;
    }
  }
}

}  // namespace

bool intersect_ground(const Ground& g, const float o[3], const float d[3], float t_max, Hit& hit) {
  GroundHit h{t_max};
  float t_road = 0.f, fp_road = 0.f;
  auto take_surface = [&](float level, bool want_road, float t) {
    float gx, gy;
    if (!solve_surface(g, o, d, level, t, gx, gy)) return;
    if (want_road) t_road = t, fp_road = d[2] - gx * d[0] - gy * d[1];
    if (t >= h.t) return;
    const float x = o[0] + t * d[0], y = o[1] + t * d[1];
    const bool road = on_road(g, x, y);
    if (g.curb_height > 0.f && road != want_road) return;
    const float inv = 1.f / std::sqrt(gx * gx + gy * gy + 1.f);
    h.t = t, h.found = true, h.nx = -gx * inv, h.ny = -gy * inv, h.nz = inv;
    h.m = road ? Material::Asphalt : raised_material(g, x, y);
  };
  // Where the ray crosses the raised level tells which surfaces it can meet:
  // off the road it lands on the raised ground, well inside a road it
  // cannot; near an edge both are solved.
  float amplitude = 0.f;
  for (const auto& w : g.waves) amplitude += std::fabs(w.amplitude);
  const int side = g.curb_height > 0.f ? raised_crossing_side(g, o, d, amplitude) : -1;
  if (side <= 0) take_surface(0.f, true, 0.f);
  if (g.curb_height > 0.f) {
    // The raised level lies curb_height above the road's: one Newton step from the road's hit.
    if (side >= 0)
      take_surface(g.curb_height, false, t_road > 0.f && fp_road < -1e-6f ? t_road + g.curb_height / fp_road : 0.f);
    hit_curb_faces(g, o, d, amplitude, h);
  }
  if (!h.found) return false;
  hit.t = h.t;
  hit.normal[0] = h.nx, hit.normal[1] = h.ny, hit.normal[2] = h.nz;
  hit.material = h.m;
  hit.reflectivity = material_info(h.m).reflectivity;
  return true;
}

bool intersect_prim(const Scene& s, uint32_t i, const float o[3], const float d[3], uint64_t key, Hit& hit) {
  const Prim& p = s.prims[i];
  uint64_t k = p.porosity > 0.f ? hash3(key, i, 0x9051) : 0;
  switch (p.shape) {
    case Shape::Box: return hit_box(s, p, o, d, k, hit);
    case Shape::Cylinder: return hit_cylinder(p, o, d, hit);
    case Shape::Ellipsoid: return hit_ellipsoid(p, o, d, k, hit);
  }
  return false;
}

bool trace(const Scene& s, const float o[3], const float d[3], float t_max, uint64_t key, TraceScratch& sc,
           Hit& hit) {
  hit.t = t_max;
  bool found = intersect_ground(s.ground, o, d, t_max, hit);
  const Grid& g = s.grid;
  if (g.nx == 0 || g.ny == 0) return found;
  if (sc.stamp.size() != s.prims.size()) sc.stamp.assign(s.prims.size(), 0), sc.ray = 0;
  if (++sc.ray == 0) std::fill(sc.stamp.begin(), sc.stamp.end(), 0), sc.ray = 1;

  // Clip the ray to the grid's rectangle.
  float t0 = 0.f, t1 = hit.t;
  const float lo[2] = {g.x0, g.y0}, hi[2] = {g.x0 + g.nx * g.cell, g.y0 + g.ny * g.cell};
  for (int a = 0; a < 2; ++a) {
    if (std::fabs(d[a]) < 1e-12f) {
      if (o[a] < lo[a] || o[a] >= hi[a]) return found;
      continue;
    }
    float ta = (lo[a] - o[a]) / d[a], tb = (hi[a] - o[a]) / d[a];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta), t1 = std::min(t1, tb);
  }
  if (t0 >= t1) return found;

  float px = o[0] + t0 * d[0], py = o[1] + t0 * d[1];
  int ix = std::clamp(int((px - g.x0) / g.cell), 0, g.nx - 1);
  int iy = std::clamp(int((py - g.y0) / g.cell), 0, g.ny - 1);
  int sx = d[0] > 0 ? 1 : -1, sy = d[1] > 0 ? 1 : -1;
  float dtx = std::fabs(d[0]) > 1e-12f ? g.cell / std::fabs(d[0]) : kInf;
  float dty = std::fabs(d[1]) > 1e-12f ? g.cell / std::fabs(d[1]) : kInf;
  float tx = std::fabs(d[0]) > 1e-12f ? (g.x0 + (ix + (sx > 0)) * g.cell - o[0]) / d[0] : kInf;
  float ty = std::fabs(d[1]) > 1e-12f ? (g.y0 + (iy + (sy > 0)) * g.cell - o[1]) / d[1] : kInf;
  float t_in = t0;
  while (true) {
    float t_out = std::min(tx, ty);
    size_t cell = size_t(iy) * g.nx + ix;
    float z_lo = o[2] + d[2] * (d[2] > 0 ? t_in : std::min(t_out, hit.t));
    if (z_lo <= g.top[cell]) {
      for (uint32_t k = g.start[cell]; k < g.start[cell + 1]; ++k) {
        uint32_t i = g.items[k];
        if (sc.stamp[i] == sc.ray) continue;
        sc.stamp[i] = sc.ray;
        found |= intersect_prim(s, i, o, d, key, hit);
      }
    }
    if (hit.t <= t_out || t_out >= t1) break;
    t_in = t_out;
    if (tx < ty) {
      ix += sx, tx += dtx;
      if (ix < 0 || ix >= g.nx) break;
    } else {
      iy += sy, ty += dty;
      if (iy < 0 || iy >= g.ny) break;
    }
  }
  return found;
}

}  // namespace tulip
