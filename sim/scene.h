// Procedural street scenes for the LiDAR simulator: a ground heightfield with
// roads and curbs, and a list of solid primitives (boxes, vertical cylinders,
// ellipsoids) indexed by a uniform 2D grid. World frame: z up, the main
// street runs along x.
#pragma once
#include <cstdint>
#include <vector>

namespace tulip {

enum class Material : uint8_t {
  Asphalt, Concrete, Terrain, Wall, Glass, Door, CarPaint, Metal, Reflector, Foliage, Bark, Person, Wood, Count
};

struct MaterialInfo {
  const char* name;
  float reflectivity;  // diffuse albedo at the sensor's wavelength, 0..1
  float dropout;       // chance a beam on it gives no return (glass, dark paint)
  float relief_m;      // sd of its small-scale relief along the normal (grass, bark), m
};
const MaterialInfo& material_info(Material m);

enum class Shape : uint8_t { Box, Cylinder, Ellipsoid };

struct Prim {
  Shape shape = Shape::Box;
  Material material = Material::Wall;
  float reflectivity = 0.5f;  // this object's albedo (material's, jittered)
  float porosity = 0.f;       // chance a beam passes through (crowns, fences, bicycles)
  int32_t facade = -1;        // Box only: index of its window pattern in Scene::facades
  float c[3] = {0, 0, 0};     // centre
  float h[3] = {1, 1, 1};     // Box: half extents; Cylinder: radius, -, half height; Ellipsoid: radii
  float cos_yaw = 1.f, sin_yaw = 0.f;  // Box: rotation about z
};

// Recessed windows (and doors on the ground floor) on a box's local -y face.
struct Facade {
  float u_spacing = 3.f, u_width = 1.4f;  // along the face (local x), window pitch and width
  float u_offset = 0.f;
  float z_base = 1.f;                     // world z of the first window sill
  float z_spacing = 3.f, z_height = 1.5f; // floor pitch, window height
  float depth = 0.25f;                    // recess depth
  int door_every = 0;                     // >0: every n-th bay has a door at ground level
  float ground_z = 0.f;                   // world z of the street in front
};

// z = z0 + slope·(x, y) + Σ waves; rectangles of `roads` lie at that height,
// everything else is raised by curb_height (sidewalks, yards, fields).
struct RoadRect {
  float x0, x1, y0, y1;
};
struct Ground {
  float z0 = 0.f, slope_x = 0.f, slope_y = 0.f;
  struct Wave {
    float kx, ky, amplitude, phase;
  };
  std::vector<Wave> waves;
  std::vector<RoadRect> roads;
  float curb_height = 0.f;
  float sidewalk_width = 2.f;  // raised concrete next to a road edge, terrain beyond
};

struct SensorPose {
  float x = 0, y = 0, z = 1.73f;           // sensor origin in the world
  float yaw = 0, pitch = 0, roll = 0;      // radians
};

struct Grid {
  float x0 = 0, y0 = 0, cell = 2.f;
  int nx = 0, ny = 0;
  std::vector<uint32_t> start;  // CSR: cell i holds items[start[i] .. start[i+1])
  std::vector<uint32_t> items;
  std::vector<float> top;       // highest z of any primitive in the cell
};

struct Scene {
  Ground ground;
  std::vector<Prim> prims;
  std::vector<Facade> facades;
  SensorPose sensor;
  Grid grid;
  const char* style = "custom";
};

enum class SceneStyle { Any, Dense, Suburban, Open };

struct SceneConfig {
  SceneStyle style = SceneStyle::Any;  // Any: drawn per scene (dense 25%, suburban 50%, open 25%)
  float sensor_height = 1.73f;         // above the road under the ego vehicle
  float extent = 110.f;                // objects are placed out to this distance (beyond max range)
  float slope_max = 0.03f;             // ground grade, rise over run
  float roughness = 0.03f;             // ground wave amplitude (m)
  float density = 1.f;                 // scales the number of cars, people, poles, trees
};

// Defaults matched to a sensor: height 1.73 m, extent = 1.3 x its max range.
struct SensorProfile;
SceneConfig default_scene_config(const SensorProfile& profile);

// A street scene drawn from `seed`; the same seed and config give the same scene.
Scene make_scene(uint64_t seed, const SceneConfig& config);

// Ground surface height at (x, y), curbs included.
float ground_height(const Ground& g, float x, float y);
bool on_road(const Ground& g, float x, float y);

// Builds scene.grid from scene.prims; call after adding primitives by hand.
void build_grid(Scene& scene, float cell = 2.f);

// Helpers to make primitives (yaw in radians).
Prim make_box(float cx, float cy, float cz, float hx, float hy, float hz, float yaw, Material m);
Prim make_cylinder(float cx, float cy, float z_bottom, float z_top, float radius, Material m);
Prim make_ellipsoid(float cx, float cy, float cz, float rx, float ry, float rz, Material m, float porosity = 0.f);

}  // namespace tulip
