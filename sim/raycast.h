// Ray casting against a Scene: the ground heightfield (roads, curbs) first,
// then the primitives met by a 2D grid walk, nearest hit wins.
#pragma once
#include <cstdint>
#include <vector>

#include "sim/scene.h"

namespace tulip {

struct Hit {
  float t = 0.f;            // distance along the unit direction
  float normal[3] = {0, 0, 1};
  float reflectivity = 0.f;
  Material material = Material::Terrain;
};

// Per-thread state: a mailbox so a primitive spanning many cells is tested
// once per ray.
struct TraceScratch {
  std::vector<uint32_t> stamp;
  uint32_t ray = 0;
};

// Nearest surface along o + t·d (|d| = 1) with 0 < t < t_max. `ray_key`
// seeds the pass-through draws of porous primitives.
bool trace(const Scene& scene, const float o[3], const float d[3], float t_max, uint64_t ray_key,
           TraceScratch& scratch, Hit& hit);

bool intersect_ground(const Ground& g, const float o[3], const float d[3], float t_max, Hit& hit);
// Tests one primitive; on a hit nearer than hit.t, updates `hit` and returns true.
bool intersect_prim(const Scene& scene, uint32_t index, const float o[3], const float d[3], uint64_t ray_key,
                    Hit& hit);

}  // namespace tulip
