// make_scene: a street along x with its buildings, traffic and furniture,
// drawn in one pass from a seeded stream.
#include <algorithm>
#include <cmath>

#include "sim/rng.h"
#include "sim/scene.h"

namespace tulip {
namespace {

constexpr float kPi = 3.14159265f;
constexpr float kFar = 1e5f;  // "unbounded" road rectangle edge

struct Street {
  SceneStyle style;
  float half_width, sidewalk, extent;
  std::vector<float> cross_x, cross_half;  // cross streets
};

struct Builder {
  Scene& s;
  Rng& rng;
  const SceneConfig& cfg;
  Street st;

  void add(const Prim& p) { s.prims.push_back(p); }
  float ground(float x, float y) const { return ground_height(s.ground, x, y); }
  bool near_cross(float x, float margin) const {
    for (size_t i = 0; i < st.cross_x.size(); ++i)
      if (std::fabs(x - st.cross_x[i]) < st.cross_half[i] + margin) return true;
    return false;
  }
  bool near_ego(float x, float y, float r) const {
    float dx = x - s.sensor.x, dy = y - s.sensor.y;
    return dx * dx + dy * dy < r * r;
  }
  // A box placed in an object frame (x, y, yaw) at offset (u along, v across).
  void add_local_box(float x, float y, float yaw, float u, float v, float z0, float z1, float hu, float hv,
                     Material m, float refl, float porosity = 0.f) {
    float c = std::cos(yaw), sn = std::sin(yaw);
    Prim p = make_box(x + c * u - sn * v, y + sn * u + c * v, 0.5f * (z0 + z1), hu, hv, 0.5f * (z1 - z0), yaw, m);
    p.reflectivity = refl, p.porosity = porosity;
    add(p);
  }

  void vehicle(float x, float y, float yaw) {
    if (near_ego(x, y, 8.f)) return;  // the longest truck's half length + the ego's
    float z = ground(x, y), paint = rng.uniform(0.06f, 0.75f);
    float r = rng.uniform();
    if (r < 0.75f) {  // cars: body + cabin + wheels, a few sizes
      static const float sizes[3][3] = {{3.8f, 1.65f, 1.45f}, {4.6f, 1.8f, 1.45f}, {4.8f, 1.95f, 1.75f}};
      const float* sz = sizes[rng.integer(0, 2)];
      float L = sz[0] * rng.uniform(0.95f, 1.05f), W = sz[1], H = sz[2], clear = 0.2f, body = 0.5f * H;
      add_local_box(x, y, yaw, 0, 0, z + clear, z + clear + body, L / 2, W / 2, Material::CarPaint, paint);
      add_local_box(x, y, yaw, -0.05f * L, 0, z + clear + body, z + H, 0.27f * L, W / 2 - 0.1f, Material::CarPaint,
                    0.4f * paint + 0.05f);
      for (int k = 0; k < 4; ++k)
        add_local_box(x, y, yaw, (k & 1 ? 1 : -1) * (L / 2 - 0.8f), (k & 2 ? 1 : -1) * (W / 2 - 0.15f), z,
                      z + clear + 0.15f, 0.33f, 0.12f, Material::Metal, 0.08f);
    } else if (r < 0.9f) {  // van
      float L = rng.uniform(5.f, 6.f), W = 2.f, H = rng.uniform(2.1f, 2.6f);
      add_local_box(x, y, yaw, 0, 0, z + 0.25f, z + H, L / 2, W / 2, Material::CarPaint, paint);
      for (int k = 0; k < 4; ++k)
        add_local_box(x, y, yaw, (k & 1 ? 1 : -1) * (L / 2 - 0.9f), (k & 2 ? 1 : -1) * (W / 2 - 0.15f), z, z + 0.4f,
                      0.36f, 0.12f, Material::Metal, 0.08f);
    } else {  // truck: cab + cargo box, high clearance
      float L = rng.uniform(7.f, 11.f), W = 2.5f, H = rng.uniform(3.f, 3.8f);
      add_local_box(x, y, yaw, L / 2 - 1.1f, 0, z + 0.6f, z + 2.9f, 1.1f, W / 2, Material::CarPaint, paint);
      add_local_box(x, y, yaw, -1.2f, 0, z + 0.9f, z + H, L / 2 - 1.2f, W / 2, Material::Metal,
                    rng.uniform(0.3f, 0.7f));
      for (int k = 0; k < 6; ++k)
        add_local_box(x, y, yaw, (k % 3 - 1) * (L / 2 - 1.2f), (k < 3 ? 1 : -1) * (W / 2 - 0.2f), z, z + 0.9f, 0.5f,
                      0.18f, Material::Metal, 0.08f);
    }
  }

  void pedestrian(float x, float y) {
    if (near_ego(x, y, 3.f)) return;
    float z = ground(x, y), h = rng.uniform(1.5f, 1.9f), r = rng.uniform(0.17f, 0.24f);
    Prim body = make_cylinder(x, y, z, z + h - 0.25f, r, Material::Person);
    body.reflectivity = rng.uniform(0.1f, 0.6f);
    add(body);
    add(make_ellipsoid(x, y, z + h - 0.12f, 0.1f, 0.1f, 0.13f, Material::Person));
  }

  void cyclist(float x, float y, float yaw) {
    if (near_ego(x, y, 4.f)) return;
    float z = ground(x, y);
    add_local_box(x, y, yaw, 0, 0, z, z + 1.f, 0.85f, 0.05f, Material::Metal, 0.4f, 0.5f);
    Prim rider = make_cylinder(x, y, z + 0.8f, z + 1.55f, 0.2f, Material::Person);
    rider.reflectivity = rng.uniform(0.1f, 0.6f);
    add(rider);
    add(make_ellipsoid(x, y, z + 1.67f, 0.11f, 0.11f, 0.13f, Material::Person));
  }

  void tree(float x, float y, float scale) {
    if (near_ego(x, y, 3.f + 3.5f * scale)) return;  // crowns reach 3.5 m
    float z = ground(x, y), trunk = rng.uniform(1.8f, 3.5f) * scale, r = rng.uniform(0.1f, 0.3f) * scale;
    add(make_cylinder(x, y, z - 0.2f, z + trunk + 0.5f, r, Material::Bark));
    float rx = rng.uniform(1.3f, 3.5f) * scale, rz = rng.uniform(1.3f, 3.f) * scale;
    Prim crown = make_ellipsoid(x, y, z + trunk + 0.7f * rz, rx, rx * rng.uniform(0.85f, 1.15f), rz,
                                Material::Foliage, rng.uniform(0.25f, 0.6f));
    crown.reflectivity = rng.uniform(0.3f, 0.5f);
    add(crown);
  }

  void bush(float x, float y) {
    if (near_ego(x, y, 4.f)) return;
    float r = rng.uniform(0.4f, 1.4f);
    add(make_ellipsoid(x, y, ground(x, y) + 0.6f * r, r, r * rng.uniform(0.7f, 1.3f), 0.8f * r, Material::Foliage,
                       rng.uniform(0.1f, 0.35f)));
  }

  // Small street furniture: bins, bollards, parked bicycles, benches, planters, signal boxes.
  void clutter(float x, float y) {
    if (near_ego(x, y, 3.f)) return;
    const float z = ground(x, y), yaw = rng.uniform(0.f, kPi);
    switch (rng.integer(0, 5)) {
      case 0: add(make_cylinder(x, y, z, z + rng.uniform(0.8f, 1.1f), rng.uniform(0.25f, 0.35f), Material::Metal)); break;
      case 1: add(make_cylinder(x, y, z, z + rng.uniform(0.7f, 1.f), 0.08f, Material::Metal)); break;
      case 2:  // a bicycle: frame and wheels seen as a thin, porous slab
        add_local_box(x, y, yaw, 0, 0, z, z + 1.f, 0.85f, 0.04f, Material::Metal, rng.uniform(0.2f, 0.5f), 0.6f);
        break;
      case 3: add_local_box(x, y, yaw, 0, 0, z + 0.4f, z + 0.85f, 0.9f, 0.25f, Material::Wood, rng.uniform(0.2f, 0.4f)); break;
      case 4:
        add_local_box(x, y, yaw, 0, 0, z, z + 0.5f, 0.5f, 0.5f, Material::Concrete, 0.35f);
        add(make_ellipsoid(x, y, z + 0.8f, 0.5f, 0.5f, 0.4f, Material::Foliage, rng.uniform(0.1f, 0.3f)));
        break;
      default:
        add_local_box(x, y, yaw, 0, 0, z, z + rng.uniform(1.f, 1.5f), 0.4f, 0.25f, Material::Metal, rng.uniform(0.2f, 0.6f));
    }
  }

  void pole(float x, float y, float side) {
    if (near_ego(x, y, 3.f)) return;
    float z = ground(x, y);
    if (rng.chance(0.6f)) {  // street lamp with an arm over the road
      float h = rng.uniform(6.f, 9.f);
      add(make_cylinder(x, y, z, z + h, rng.uniform(0.08f, 0.15f), Material::Metal));
      add(make_box(x, y - side * 0.8f, z + h - 0.1f, 0.08f, 0.8f, 0.06f, 0.f, Material::Metal));
    } else {  // sign: thin pole and a retro-reflective plate facing traffic
      float h = rng.uniform(2.f, 3.f);
      add(make_cylinder(x, y, z, z + h, 0.04f, Material::Metal));
      float a = rng.uniform(0.25f, 0.45f);
      add(make_box(x, y, z + h + a, 0.02f, a, a, rng.uniform(-0.3f, 0.3f), Material::Reflector));
    }
  }

  // A building along the street on `side` (+1: y > 0); its window face looks at the road.
  void building(float x0, float x1, float side, float setback, float height, bool windows) {
    float depth = rng.uniform(8.f, 16.f), cx = 0.5f * (x0 + x1), hx = 0.5f * (x1 - x0);
    float cy = side * (setback + 0.5f * depth);
    float zg = std::min({ground(x0, side * setback), ground(x1, side * setback), ground(cx, side * setback)});
    float zb = zg - 1.f, zt = zg + height;
    Prim p = make_box(cx, cy, 0.5f * (zb + zt), hx, 0.5f * depth, 0.5f * (zt - zb), side > 0 ? 0.f : kPi,
                      Material::Wall);
    p.reflectivity = rng.uniform(0.25f, 0.65f);
    if (windows && height > 3.f) {
      Facade f;
      f.u_spacing = rng.uniform(2.4f, 4.f);
      f.u_width = std::min(rng.uniform(0.9f, 1.8f), f.u_spacing - 0.6f);
      f.u_offset = rng.uniform(0.f, f.u_spacing);
      f.ground_z = zg;
      f.z_base = zg + rng.uniform(0.8f, 1.2f);
      f.z_spacing = rng.uniform(2.8f, 3.6f);
      f.z_height = rng.uniform(1.1f, 1.8f);
      f.depth = rng.uniform(0.12f, 0.4f);
      f.door_every = rng.chance(0.7f) ? rng.integer(2, 6) : 0;
      p.facade = int32_t(s.facades.size());
      s.facades.push_back(f);
    }
    add(p);
  }

  // Front fence, wall or hedge along a property line, with a driveway gap.
  void boundary(float x0, float x1, float side, float y) {
    float gap = rng.uniform(x0, x1), gw = rng.chance(0.5f) ? rng.uniform(2.5f, 4.f) : 0.f;
    int kind = rng.integer(0, 2);
    float h = kind == 0 ? rng.uniform(1.f, 1.8f) : kind == 1 ? rng.uniform(0.6f, 2.f) : rng.uniform(0.9f, 2.f);
    float th = kind == 2 ? rng.uniform(0.3f, 0.6f) : 0.05f + 0.1f * (kind == 1);
    Material m = kind == 0 ? Material::Wood : kind == 1 ? Material::Wall : Material::Foliage;
    float por = kind == 0 ? rng.uniform(0.2f, 0.6f) : kind == 2 ? rng.uniform(0.05f, 0.25f) : 0.f;
    for (int part = 0; part < 2; ++part) {
      float a = part == 0 ? x0 : std::min(x1, gap + gw / 2), b = part == 0 ? std::max(x0, gap - gw / 2) : x1;
      if (b - a < 0.5f) continue;
      float cx = 0.5f * (a + b), z = ground(cx, side * y) - 0.1f;
      Prim p = make_box(cx, side * y, z + 0.5f * (h + 0.1f), 0.5f * (b - a), th, 0.5f * (h + 0.1f), 0.f, m);
      p.porosity = por;
      add(p);
    }
  }
};

Street draw_street(Rng& rng, const SceneConfig& cfg) {
  Street st;
  st.style = cfg.style;
  if (st.style == SceneStyle::Any) {
    float u = rng.uniform();
    st.style = u < 0.25f ? SceneStyle::Dense : u < 0.75f ? SceneStyle::Suburban : SceneStyle::Open;
  }
  st.extent = cfg.extent;
  switch (st.style) {
    case SceneStyle::Dense: st.half_width = rng.uniform(2.8f, 4.2f), st.sidewalk = rng.uniform(1.5f, 3.5f); break;
    case SceneStyle::Suburban: st.half_width = rng.uniform(3.2f, 5.f), st.sidewalk = rng.uniform(1.5f, 2.5f); break;
    default: st.half_width = rng.uniform(3.5f, 8.f), st.sidewalk = rng.uniform(0.f, 2.f); break;
  }
  int crosses = rng.integer(0, 2);
  for (int i = 0; i < crosses; ++i) {
    st.cross_x.push_back(rng.uniform(-0.7f, 0.7f) * st.extent);
    st.cross_half.push_back(rng.uniform(3.f, 6.f));
  }
  return st;
}

void draw_ground(Ground& g, Rng& rng, const SceneConfig& cfg, const Street& st) {
  g.z0 = 0.f;
  g.slope_x = rng.uniform(-1.f, 1.f) * cfg.slope_max;
  g.slope_y = rng.uniform(-0.3f, 0.3f) * cfg.slope_max;
  for (int i = 0; i < 3; ++i) {
    float wl = rng.uniform(4.f, 40.f), dir = rng.uniform(0.f, 2 * kPi);
    g.waves.push_back({2 * kPi / wl * std::cos(dir), 2 * kPi / wl * std::sin(dir),
                       cfg.roughness * rng.uniform(0.3f, 1.f) / (1.f + i), rng.uniform(0.f, 2 * kPi)});
  }
  g.curb_height = rng.uniform(0.08f, 0.18f);
  g.sidewalk_width = st.sidewalk;
  g.roads.push_back({-kFar, kFar, -st.half_width, st.half_width});
  for (size_t i = 0; i < st.cross_x.size(); ++i)
    g.roads.push_back({st.cross_x[i] - st.cross_half[i], st.cross_x[i] + st.cross_half[i], -kFar, kFar});
}

void draw_buildings(Builder& b) {
  const Street& st = b.st;
  Rng& rng = b.rng;
  float curb = st.half_width + st.sidewalk;
  for (float side : {-1.f, 1.f}) {
    for (float x = -st.extent - rng.uniform(0.f, 10.f); x < st.extent;) {
      float len, gap, setback, height;
      switch (st.style) {
        case SceneStyle::Dense:
          len = rng.uniform(10.f, 30.f), gap = rng.chance(0.2f) ? rng.uniform(2.f, 10.f) : 0.f;
          setback = curb + (rng.chance(0.7f) ? 0.f : rng.uniform(0.f, 2.f)), height = rng.uniform(7.f, 25.f);
          break;
        case SceneStyle::Suburban:
          len = rng.uniform(8.f, 16.f), gap = rng.uniform(3.f, 14.f);
          setback = curb + rng.uniform(3.f, 10.f), height = rng.uniform(4.f, 9.f);
          break;
        default:
          len = rng.uniform(10.f, 40.f), gap = rng.uniform(10.f, 80.f);
          setback = curb + rng.uniform(5.f, 40.f), height = rng.uniform(3.f, 14.f);
          break;
      }
      float x1 = x + len;
      bool blocked = false;
      for (size_t i = 0; i < st.cross_x.size(); ++i)
        blocked |= x1 > st.cross_x[i] - st.cross_half[i] - st.sidewalk && x < st.cross_x[i] + st.cross_half[i] + st.sidewalk;
      if (!blocked) {
        b.building(x, x1, side, setback, height, rng.chance(0.85f));
        if (st.style == SceneStyle::Suburban && rng.chance(0.6f)) b.boundary(x - gap / 2, x1 + gap / 2, side, curb + 0.4f);
        if (rng.chance(st.style == SceneStyle::Dense ? 0.4f : st.style == SceneStyle::Suburban ? 0.15f : 0.f))  // a row behind
          b.building(x, x1, side, setback + rng.uniform(18.f, 35.f), height + rng.uniform(0.f, 20.f), rng.chance(0.5f));
        if (st.style == SceneStyle::Suburban)
          for (int k = rng.integer(0, 3); k > 0; --k)
            b.bush(rng.uniform(x, x1), side * rng.uniform(curb + 1.f, setback - 0.5f));
      }
      x = x1 + gap;
    }
  }
}

void draw_traffic(Builder& b) {
  const Street& st = b.st;
  Rng& rng = b.rng;
  float density = b.cfg.density;
  float parked = st.style == SceneStyle::Dense ? 0.7f : st.style == SceneStyle::Suburban ? 0.5f : 0.15f;
  for (float side : {-1.f, 1.f}) {
    for (float x = -st.extent; x < st.extent;) {
      float len = rng.uniform(4.f, 6.f);
      if (rng.chance(parked * density) && !b.near_cross(x, 3.f))
        b.vehicle(x, side * (st.half_width - 1.05f), (rng.chance(0.85f) ? 0.f : kPi) + rng.normal(0.f, 0.03f));
      x += len + rng.uniform(0.5f, 3.f);
    }
  }
  int moving = int(rng.integer(0, 6) * density);
  for (int i = 0; i < moving; ++i) {
    float side = rng.chance(0.5f) ? 1.f : -1.f, x = rng.uniform(-0.8f, 0.8f) * st.extent;
    float lane = side * st.half_width * rng.uniform(0.3f, 0.5f);
    if (std::fabs(x - b.s.sensor.x) < 8.f && std::fabs(lane - b.s.sensor.y) < 2.f) continue;
    b.vehicle(x, lane, (side > 0 ? kPi : 0.f) + rng.normal(0.f, 0.02f));
  }
  for (size_t i = 0; i < st.cross_x.size(); ++i)
    for (int k = rng.integer(0, 3); k > 0; --k) {
      float y = (rng.chance(0.5f) ? 1.f : -1.f) * rng.uniform(st.half_width + 4.f, 0.6f * st.extent);
      b.vehicle(st.cross_x[i] + rng.uniform(-0.5f, 0.5f) * st.cross_half[i], y, kPi / 2 + rng.normal(0.f, 0.02f));
    }
  int cyclists = int(rng.integer(0, 2) * density);
  for (int i = 0; i < cyclists; ++i) {
    float side = rng.chance(0.5f) ? 1.f : -1.f;
    b.cyclist(rng.uniform(-0.6f, 0.6f) * st.extent, side * (st.half_width - 2.5f), side > 0 ? kPi : 0.f);
  }
}

// Fields beside a road: scattered trees and bushes, a fence line, and
// (as along most country roads) rows of trees and shrubs on the verges.
void draw_countryside(Builder& b) {
  const Street& st = b.st;
  Rng& rng = b.rng;
  const float density = b.cfg.density, curb = st.half_width + st.sidewalk;
  for (int k = int(rng.integer(10, 40) * density); k > 0; --k) {
    float x = rng.uniform(-st.extent, st.extent), y = (rng.chance(0.5f) ? 1.f : -1.f) * rng.uniform(curb + 2.f, st.extent);
    if (rng.chance(0.6f)) b.tree(x, y, rng.uniform(0.8f, 1.4f)); else b.bush(x, y);
  }
  if (rng.chance(0.5f)) {
    float side = rng.chance(0.5f) ? 1.f : -1.f;
    b.boundary(-st.extent, st.extent, side, curb + rng.uniform(1.f, 4.f));
  }
  for (float side : {-1.f, 1.f}) {
    if (!rng.chance(0.6f * density)) continue;
    const float y = curb + rng.uniform(1.5f, 8.f), spacing = rng.uniform(6.f, 14.f);
    for (float x = -st.extent + rng.uniform(0.f, spacing); x < st.extent; x += spacing * rng.uniform(0.7f, 1.3f)) {
      if (b.near_cross(x, 2.f)) continue;
      if (rng.chance(0.7f)) b.tree(x, side * (y + rng.uniform(-1.f, 1.f)), rng.uniform(0.8f, 1.3f));
      else b.bush(x, side * (y + rng.uniform(-1.f, 1.f)));
    }
  }
}

void draw_furniture(Builder& b) {
  const Street& st = b.st;
  Rng& rng = b.rng;
  float density = b.cfg.density;
  float curb = st.half_width + st.sidewalk;
  int people = int((st.style == SceneStyle::Dense ? rng.integer(4, 16) : rng.integer(0, 6)) * density);
  for (int i = 0; i < people; ++i) {
    float side = rng.chance(0.5f) ? 1.f : -1.f;
    float y = rng.chance(0.85f) ? side * rng.uniform(st.half_width + 0.3f, curb + 0.2f) : rng.uniform(-1.f, 1.f) * st.half_width;
    b.pedestrian(rng.uniform(-0.6f, 0.6f) * st.extent, y);
  }
  const float clutter_every = st.style == SceneStyle::Dense ? 6.f : st.style == SceneStyle::Suburban ? 18.f : 60.f;
  for (float side : {-1.f, 1.f})  // on the sidewalk, by the curb or the house fronts
    for (float x = -st.extent + rng.uniform(0.f, clutter_every); x < st.extent; x += clutter_every * rng.uniform(0.5f, 1.5f))
      if (!b.near_cross(x, 1.f) && st.sidewalk > 1.f && rng.chance(density))
        b.clutter(x, side * (st.half_width + (rng.chance(0.5f) ? 0.5f : st.sidewalk - 0.5f)));
  float tree_p = st.style == SceneStyle::Dense ? 0.3f : st.style == SceneStyle::Suburban ? 0.75f : 0.5f;
  for (float side : {-1.f, 1.f}) {
    float spacing = rng.uniform(20.f, 35.f);
    for (float x = -st.extent + rng.uniform(0.f, spacing); x < st.extent; x += spacing)
      if (!b.near_cross(x, 1.f)) b.pole(x, side * (st.half_width + 0.4f), side);
    for (int k = int(rng.integer(0, 4) * density); k > 0; --k) {
      float x = rng.uniform(-st.extent, st.extent);
      if (!b.near_cross(x, 1.f)) b.pole(x, side * (st.half_width + 0.3f), side);
    }
    if (rng.chance(tree_p)) {
      float tree_spacing = rng.uniform(7.f, 15.f);
      for (float x = -st.extent + rng.uniform(0.f, tree_spacing); x < st.extent; x += tree_spacing * rng.uniform(0.8f, 1.3f))
        if (!b.near_cross(x, 2.f) && st.sidewalk > 1.2f)
          b.tree(x, side * (st.half_width + std::min(1.2f, 0.5f * st.sidewalk)), st.style == SceneStyle::Dense ? 0.8f : 1.f);
    }
  }
  if (st.style == SceneStyle::Open) draw_countryside(b);
}

}  // namespace

Scene make_scene(uint64_t seed, const SceneConfig& cfg) {
  Scene s;
  Rng rng(seed);
  Builder b{s, rng, cfg, draw_street(rng, cfg)};
  draw_ground(s.ground, rng, cfg, b.st);
  static const char* names[] = {"any", "dense", "suburban", "open"};
  s.style = names[int(b.st.style)];

  // Ego vehicle in a lane; its body follows the ground's grade.
  s.sensor.x = 0.f;
  s.sensor.y = (rng.chance(0.5f) ? 1.f : -1.f) * b.st.half_width * rng.uniform(0.2f, 0.5f);
  s.sensor.z = ground_height(s.ground, s.sensor.x, s.sensor.y) + cfg.sensor_height;
  s.sensor.yaw = (rng.chance(0.5f) ? 0.f : kPi) + rng.normal(0.f, 0.05f);
  s.sensor.pitch = -std::atan(s.ground.slope_x);
  s.sensor.roll = std::atan(s.ground.slope_y);

  draw_buildings(b);
  draw_traffic(b);
  draw_furniture(b);
  build_grid(s);
  return s;
}

}  // namespace tulip
