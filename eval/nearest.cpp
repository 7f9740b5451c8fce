#include "eval/nearest.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <tuple>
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

// Distinct points of a cloud: range-image clouds hold thousands of copies of
// the origin, and a query there would visit every copy. -0 is folded into +0.
std::vector<float> unique_points(const float* p, size_t n) {
  struct Rec {
    uint32_t x, y, z;
    bool operator<(const Rec& o) const { return std::tie(x, y, z) < std::tie(o.x, o.y, o.z); }
    bool operator==(const Rec& o) const { return x == o.x && y == o.y && z == o.z; }
  };
  auto bits = [](float v) {
    v += 0.f;
    uint32_t u;
    std::memcpy(&u, &v, 4);
    return u;
  };
  static_assert(sizeof(Rec) == 3 * sizeof(float));
  std::vector<Rec> recs(n);
  for (size_t i = 0; i < n; ++i) recs[i] = {bits(p[3 * i]), bits(p[3 * i + 1]), bits(p[3 * i + 2])};
  std::sort(recs.begin(), recs.end());
  recs.erase(std::unique(recs.begin(), recs.end()), recs.end());
  std::vector<float> out(3 * recs.size());
  std::memcpy(out.data(), recs.data(), out.size() * sizeof(float));  // Rec is three packed 32-bit words
  return out;
}

// A KD-tree over the distinct points of one cloud.
class Index {
 public:
  Index(const float* xyz, size_t n)
      : points_(unique_points(xyz, n)), cloud_{points_.data(), points_.size() / 3},
        tree_(3, cloud_, nanoflann::KDTreeSingleIndexAdaptorParams(32)) {
    tree_.buildIndex();
  }
  // Consecutive queries of a range-image cloud are neighbours: the previous
  // answer, as a starting bound, lets the search prune most of the tree.
  // Exact: the bound is a real point's distance, so nothing closer is missed.
  std::vector<float> query(const float* q, size_t nq) const {
    std::vector<float> out(nq);
    uint32_t prev = 0;
    for (size_t i = 0; i < nq; ++i) {
      const float* p = q + 3 * i;
      const float* s = points_.data() + 3 * size_t(prev);
      const float dx = p[0] - s[0], dy = p[1] - s[1], dz = p[2] - s[2];
      nanoflann::KNNResultSet<float, uint32_t> rs(1);
      rs.init(&prev, &out[i]);
      rs.addPoint(dx * dx + dy * dy + dz * dz, prev);
      tree_.findNeighbors(rs, p, nanoflann::SearchParams(32, 0.f, false));
    }
    return out;
  }

 private:
  std::vector<float> points_;
  Cloud cloud_;
  Tree tree_;
};

void check_finite(const float* p, size_t n, const char* what) {
  for (size_t i = 0; i < 3 * n; ++i)
    if (!std::isfinite(p[i])) throw DataError(std::string("nearest neighbours: non-finite coordinate in ") + what);
}

}  // namespace

std::vector<float> nearest_sq_dist(const float* query, size_t nq, const float* ref, size_t nr) {
  if (nr == 0) throw UsageError("nearest neighbours: empty reference cloud");
  check_finite(query, nq, "query cloud");
  check_finite(ref, nr, "reference cloud");
  return Index(ref, nr).query(query, nq);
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
  check_finite(gt, ng, "ground-truth cloud");
  check_finite(pred, np, "predicted cloud");
  const Index to_gt(gt, ng), to_pred(pred, np);
  for (const auto& d : {to_pred.query(gt, ng), to_gt.query(pred, np)}) {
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
