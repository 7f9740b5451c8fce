#include "eval/nearest.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <nanoflann.hpp>

#include "util/error.h"

namespace tulip {

namespace {

struct Cloud {
  const float* xyz;
  size_t n;
  size_t kdtree_get_point_count() const { return n; }
  float kdtree_get_pt(size_t i, size_t d) const { return xyz[3 * i + d]; }
  template <class BBox>
  bool kdtree_get_bbox(BBox&) const { return false; }
};

using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, Cloud>, Cloud, 3, uint32_t>;

// Distinct points of a cloud plus, for each input point, the index of its copy.
struct Unique {
  std::vector<float> xyz;
  std::vector<uint32_t> of_point;
};

Unique unique_points(const float* p, size_t n) {
  std::vector<uint32_t> order(n);
  for (size_t i = 0; i < n; ++i) order[i] = uint32_t(i);
  auto key = [p](uint32_t i) { return std::make_tuple(p[3 * i], p[3 * i + 1], p[3 * i + 2]); };
  std::sort(order.begin(), order.end(), [&](uint32_t a, uint32_t b) { return key(a) < key(b); });
  Unique u;
  u.of_point.resize(n);
  for (size_t k = 0; k < n; ++k) {
    const uint32_t i = order[k];
    if (k == 0 || key(i) != key(order[k - 1])) u.xyz.insert(u.xyz.end(), p + 3 * i, p + 3 * i + 3);
    u.of_point[i] = uint32_t(u.xyz.size() / 3 - 1);
  }
  return u;
}

void check_finite(const float* p, size_t n, const char* what) {
  for (size_t i = 0; i < 3 * n; ++i)
    if (!std::isfinite(p[i])) throw DataError(std::string("nearest neighbours: non-finite coordinate in ") + what);
}

}  // namespace

std::vector<float> nearest_sq_dist(const float* query, size_t nq, const float* ref, size_t nr) {
  if (nr == 0) throw UsageError("nearest neighbours: empty reference cloud");
  check_finite(query, nq, "query cloud");
  check_finite(ref, nr, "reference cloud");
  const Unique r = unique_points(ref, nr);
  const Unique q = unique_points(query, nq);
  Cloud cloud{r.xyz.data(), r.xyz.size() / 3};
  Tree tree(3, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(16));
  tree.buildIndex();
  const size_t nu = q.xyz.size() / 3;
  std::vector<float> per_unique(nu);
  for (size_t i = 0; i < nu; ++i) {
    uint32_t idx;
    float d;
    nanoflann::KNNResultSet<float, uint32_t> rs(1);
    rs.init(&idx, &d);
    tree.findNeighbors(rs, q.xyz.data() + 3 * i, nanoflann::SearchParams(32, 0.f, false));
    per_unique[i] = d;
  }
  std::vector<float> out(nq);
  for (size_t i = 0; i < nq; ++i) out[i] = per_unique[q.of_point[i]];
  return out;
}

std::vector<float> nearest_sq_dist_brute(const float* query, size_t nq, const float* ref, size_t nr) {
  if (nr == 0) throw UsageError("nearest neighbours: empty reference cloud");
  std::vector<float> out(nq, std::numeric_limits<float>::infinity());
  for (size_t i = 0; i < nq; ++i)
    for (size_t j = 0; j < nr; ++j) {
      const float dx = query[3 * i] - ref[3 * j], dy = query[3 * i + 1] - ref[3 * j + 1],
                  dz = query[3 * i + 2] - ref[3 * j + 2];
      out[i] = std::min(out[i], dx * dx + dy * dy + dz * dz);
    }
  return out;
}

Chamfer chamfer(const float* gt, size_t ng, const float* pred, size_t np) {
  if (ng == 0 || np == 0) throw UsageError("chamfer distance: empty cloud");
  Chamfer c;
  for (const auto& d : {nearest_sq_dist(gt, ng, pred, np), nearest_sq_dist(pred, np, gt, ng)}) {
    double sq = 0, plain = 0;
    for (float v : d) {
      sq += v;
      plain += std::sqrt(double(v));
    }
    c.sq_m2 += sq / double(d.size());
    c.m += plain / double(d.size());
  }
  return c;
}

}  // namespace tulip
