#include <algorithm>
#include <cmath>

#include "lidar/profile.h"
#include "sim/scene.h"

namespace tulip {

const MaterialInfo& material_info(Material m) {
  // Albedos near 905 nm; dropouts for surfaces that often give no echo;
  // relief: grass and soil are rough at the scale of a beam's spacing.
  static const MaterialInfo table[] = {
      {"asphalt", 0.18f, 0.f, 0.003f},    {"concrete", 0.35f, 0.f, 0.003f}, {"terrain", 0.30f, 0.f, 0.04f},
      {"wall", 0.45f, 0.f, 0.005f},       {"glass", 0.08f, 0.6f, 0.f},      {"door", 0.30f, 0.f, 0.f},
      {"car_paint", 0.35f, 0.05f, 0.f},   {"metal", 0.40f, 0.f, 0.f},       {"reflector", 0.95f, 0.f, 0.f},
      {"foliage", 0.40f, 0.f, 0.f},       {"bark", 0.25f, 0.f, 0.02f},      {"person", 0.30f, 0.f, 0.03f},
      {"wood", 0.35f, 0.f, 0.01f},
  };
  static_assert(sizeof(table) / sizeof(table[0]) == size_t(Material::Count), "one entry per material");
  return table[size_t(m)];
}

SceneConfig default_scene_config(const SensorProfile& profile) {
  SceneConfig c;
  c.sensor_height = 1.73f;
  c.extent = std::max(30.f, 1.3f * profile.max_range);
  return c;
}

Prim make_box(float cx, float cy, float cz, float hx, float hy, float hz, float yaw, Material m) {
  Prim p;
  p.shape = Shape::Box, p.material = m, p.reflectivity = material_info(m).reflectivity;
  p.c[0] = cx, p.c[1] = cy, p.c[2] = cz, p.h[0] = hx, p.h[1] = hy, p.h[2] = hz;
  p.cos_yaw = std::cos(yaw), p.sin_yaw = std::sin(yaw);
  return p;
}

Prim make_cylinder(float cx, float cy, float z_bottom, float z_top, float radius, Material m) {
  Prim p;
  p.shape = Shape::Cylinder, p.material = m, p.reflectivity = material_info(m).reflectivity;
  p.c[0] = cx, p.c[1] = cy, p.c[2] = 0.5f * (z_bottom + z_top);
  p.h[0] = p.h[1] = radius, p.h[2] = 0.5f * (z_top - z_bottom);
  return p;
}

Prim make_ellipsoid(float cx, float cy, float cz, float rx, float ry, float rz, Material m, float porosity) {
  Prim p;
  p.shape = Shape::Ellipsoid, p.material = m, p.reflectivity = material_info(m).reflectivity;
  p.porosity = porosity;
  p.c[0] = cx, p.c[1] = cy, p.c[2] = cz, p.h[0] = rx, p.h[1] = ry, p.h[2] = rz;
  return p;
}

namespace {
// Axis-aligned xy bounds of a primitive.
void xy_bounds(const Prim& p, float& x0, float& x1, float& y0, float& y1) {
  float ex = p.h[0], ey = p.h[1];
  if (p.shape == Shape::Box) {
    ex = std::fabs(p.cos_yaw) * p.h[0] + std::fabs(p.sin_yaw) * p.h[1];
    ey = std::fabs(p.sin_yaw) * p.h[0] + std::fabs(p.cos_yaw) * p.h[1];
  }
  x0 = p.c[0] - ex, x1 = p.c[0] + ex, y0 = p.c[1] - ey, y1 = p.c[1] + ey;
}
}  // namespace

void build_grid(Scene& s, float cell) {
  Grid& g = s.grid;
  g = Grid{};
  g.cell = cell;
  if (s.prims.empty()) return;
  float bx0 = 1e30f, bx1 = -1e30f, by0 = 1e30f, by1 = -1e30f;
  for (const auto& p : s.prims) {
    float x0, x1, y0, y1;
    xy_bounds(p, x0, x1, y0, y1);
    bx0 = std::min(bx0, x0), bx1 = std::max(bx1, x1), by0 = std::min(by0, y0), by1 = std::max(by1, y1);
  }
  g.x0 = bx0 - 0.01f, g.y0 = by0 - 0.01f;
  g.nx = std::max(1, int(std::ceil((bx1 - g.x0 + 0.01f) / cell)));
  g.ny = std::max(1, int(std::ceil((by1 - g.y0 + 0.01f) / cell)));
  size_t cells = size_t(g.nx) * g.ny;
  std::vector<uint32_t> count(cells + 1, 0);
  g.top.assign(cells, -1e30f);
  auto range = [&](const Prim& p, int& ix0, int& ix1, int& iy0, int& iy1) {
    float x0, x1, y0, y1;
    xy_bounds(p, x0, x1, y0, y1);
    ix0 = std::clamp(int((x0 - g.x0) / cell), 0, g.nx - 1), ix1 = std::clamp(int((x1 - g.x0) / cell), 0, g.nx - 1);
    iy0 = std::clamp(int((y0 - g.y0) / cell), 0, g.ny - 1), iy1 = std::clamp(int((y1 - g.y0) / cell), 0, g.ny - 1);
  };
  for (const auto& p : s.prims) {
    int ix0, ix1, iy0, iy1;
    range(p, ix0, ix1, iy0, iy1);
    for (int iy = iy0; iy <= iy1; ++iy)
      for (int ix = ix0; ix <= ix1; ++ix) {
        size_t c = size_t(iy) * g.nx + ix;
        ++count[c + 1];
        g.top[c] = std::max(g.top[c], p.c[2] + p.h[2]);
      }
  }
  for (size_t c = 0; c < cells; ++c) count[c + 1] += count[c];
  g.start = count;
  g.items.resize(count[cells]);
  for (uint32_t i = 0; i < s.prims.size(); ++i) {
    int ix0, ix1, iy0, iy1;
    range(s.prims[i], ix0, ix1, iy0, iy1);
    for (int iy = iy0; iy <= iy1; ++iy)
      for (int ix = ix0; ix <= ix1; ++ix) g.items[count[size_t(iy) * g.nx + ix]++] = i;
  }
}

}  // namespace tulip
