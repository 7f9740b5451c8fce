#include "lidar/point_cloud.h"

#include <string>

#include "util/error.h"

namespace tulip {

void check_ring_field(const PointCloud& cloud, const std::vector<int>& ring) {
  if (ring.size() != cloud.size())
    throw DataError("the ring field has " + std::to_string(ring.size()) + " entries for " +
                    std::to_string(cloud.size()) + " points");
}

}  // namespace tulip
