#include "lidar/rings.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

#include "lidar/fast_angles.h"
#include "util/error.h"
#include "util/simd.h"

namespace tulip {

namespace {

double wrap180(double d) {  // into [-180, 180)
  if (d >= -180.0 && d < 180.0) return d;  // the usual cases without fmod, which is slow
  if (d >= 180.0 && d < 540.0) return d - 360.0;
  if (d >= -540.0 && d < -180.0) return d + 360.0;
  d = std::fmod(d + 180.0, 360.0);
  return (d < 0 ? d + 360.0 : d) - 180.0;
}

// Finite and away from the origin. Bitwise & and | on ints: branches (&& ||)
// would stop loops over it from vectorizing.
__attribute__((always_inline)) inline bool has_return(const Point& q) {
  const int away = int(q.x != 0.f) | int(q.y != 0.f) | int(q.z != 0.f);
  return (int(finite_xyz(q)) & away) != 0;
}

__attribute__((always_inline)) inline float elevation_deg(const Point& q) {
  return fast_atan2_deg(q.z, std::sqrt(q.x * q.x + q.y * q.y));
}

// The azimuth and whether it has a return, and the elevation, of every
// point, in passes the compiler vectorizes (most of the time of ring
// recovery on a full scan).
TULIP_CLONES
void azimuths_deg(const Point* q, size_t n, float* az, uint8_t* ret) {
  for (size_t i = 0; i < n; ++i) {
    az[i] = fast_atan2_deg(q[i].y, q[i].x);
    ret[i] = has_return(q[i]);
  }
}

TULIP_CLONES
void elevations_deg(const Point* q, size_t n, float* out) {
  for (size_t i = 0; i < n; ++i) out[i] = elevation_deg(q[i]);
}

// The points with a return, in storage order, with their angles (elevations
// only when asked).
struct Sweep {
  std::vector<size_t> index;
  std::vector<double> azimuth;  // degrees
  std::vector<float> elevation;
};

Sweep sweep_of(const PointCloud& cloud, bool with_elevation) {
  const size_t n = cloud.size();
  std::vector<float> az(n), el(with_elevation ? n : 0);
  std::vector<uint8_t> ret(n);
  azimuths_deg(cloud.points.data(), n, az.data(), ret.data());
  if (with_elevation) elevations_deg(cloud.points.data(), n, el.data());
  Sweep s;
  s.index.resize(n);
  s.azimuth.resize(n);
  s.elevation.resize(el.size());
  size_t m = 0;  // written unconditionally, kept where the point has a return: no branch to mispredict
  for (size_t i = 0; i < n; ++i) {
    s.index[m] = i;
    s.azimuth[m] = az[i];
    if (with_elevation) s.elevation[m] = el[i];
    m += ret[i];
  }
  s.index.resize(m);
  s.azimuth.resize(m);
  if (with_elevation) s.elevation.resize(m);
  return s;
}

// +1 when the azimuth grows from point to point, -1 when it falls, 0 unknown;
// only small steps count (jumps are gaps and seams).
int rotation(const std::vector<double>& az) {
  double sum = 0;
  for (size_t i = 1; i < az.size(); ++i) {
    const double d = wrap180(az[i] - az[i - 1]);
    if (std::fabs(d) < 10.0) sum += d;
  }
  return sum > 0 ? 1 : sum < 0 ? -1 : 0;
}

bool far_side(double rho) { return rho > 90.0 && rho < 270.0; }

// Where new rings start: rho (azimuth from the seam, in [0, 360)) jumps back
// by more than min_jump, with the far side of the turn reached both since the
// last ring start and before the next jump: jitter around the seam, and a
// first or last ring reaching a little past it, start no ring.
std::vector<size_t> seam_jumps(const std::vector<double>& rho, double min_jump) {
  std::vector<size_t> jumps;
  for (size_t i = 1; i < rho.size(); ++i)
    if (rho[i] < rho[i - 1] - min_jump) jumps.push_back(i);
  jumps.push_back(rho.size());
  std::vector<size_t> starts{0};
  bool far_before = false;
  size_t from = 0;
  for (size_t k = 0; k + 1 < jumps.size(); ++k) {
    for (size_t i = from; i < jumps[k]; ++i) far_before = far_before || far_side(rho[i]);
    bool far_after = false;
    for (size_t i = jumps[k]; i < jumps[k + 1] && !far_after; ++i) far_after = far_side(rho[i]);
    from = jumps[k];
    if (far_before && far_after) {
      starts.push_back(jumps[k]);
      far_before = false;
    }
  }
  return starts;
}

float median_of(std::vector<float> v) {
  if (v.empty()) return std::numeric_limits<float>::quiet_NaN();
  auto mid = v.begin() + std::ptrdiff_t(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

// Median elevation of sweep points [a, b) lying away from the seam.
float core_elevation(const Sweep& s, const std::vector<double>& rho, size_t a, size_t b, double window) {
  std::vector<float> e;
  for (size_t i = a; i < b; ++i)
    if (rho[i] >= window && rho[i] <= 360.0 - window) e.push_back(s.elevation[i]);
  return median_of(std::move(e));
}

// Median elevation of sweep points [a, b), any span.
float span_median(const Sweep& s, size_t a, size_t b) {
  return median_of(std::vector<float>(s.elevation.begin() + std::ptrdiff_t(a), s.elevation.begin() + std::ptrdiff_t(b)));
}

// The 5th smallest of 8 (what nth_element gives as their median): a
// 19-comparator sorting network, without branches.
float median8(const float* p) {
  float v[8];
  std::copy(p, p + 8, v);
  static constexpr int kNet[19][2] = {{0, 2}, {1, 3}, {4, 6}, {5, 7}, {0, 4}, {1, 5}, {2, 6}, {3, 7}, {0, 1}, {2, 3},
                                      {4, 5}, {6, 7}, {2, 4}, {3, 5}, {1, 4}, {3, 6}, {1, 2}, {3, 4}, {5, 6}};
  for (const auto& c : kNet) {
    const float lo = std::min(v[c[0]], v[c[1]]), hi = std::max(v[c[0]], v[c[1]]);
    v[c[0]] = lo, v[c[1]] = hi;
  }
  return v[4];
}

// The same for a span of at most kMaxSpan, without allocating.
constexpr size_t kMaxSpan = 8;
float span_elevation(const Sweep& s, size_t a, size_t b) {
  if (b <= a) return std::numeric_limits<float>::quiet_NaN();
  const size_t n = b - a;
  if (n == kMaxSpan) return median8(s.elevation.data() + a);
  float v[kMaxSpan];  // on the stack: this runs for every point near the seam
  std::copy(s.elevation.begin() + std::ptrdiff_t(a), s.elevation.begin() + std::ptrdiff_t(b), v);
  std::nth_element(v, v + n / 2, v + n);
  return v[n / 2];
}

// Medians are flat near a step: the exact split within `k` points of `j` is
// where the fewest points sit nearer the other side's median elevation.
size_t sharpen(const Sweep& s, size_t a, size_t j, size_t c) {
  constexpr size_t k = kMaxSpan;
  const size_t lo = std::max(a + 1, j >= k ? j - k : size_t(0)), hi = std::min(c - 1, j + k);
  const float left = span_elevation(s, std::max(a, lo >= k ? lo - k : size_t(0)), lo);
  const float right = span_elevation(s, hi, std::min(c, hi + k));
  auto nearer_left = [&](size_t i) { return std::fabs(s.elevation[i] - left) < std::fabs(s.elevation[i] - right); };
  long cost = 0;  // split at lo: every left-like point of [lo, hi) misplaced
  for (size_t i = lo; i < hi; ++i) cost += nearer_left(i);
  long best = cost;
  size_t best_j = lo;
  for (size_t i = lo; i < hi; ++i) {
    cost += nearer_left(i) ? -1 : 1;
    if (cost < best) best = cost, best_j = i + 1;
  }
  return best_j;
}

// The ring boundary between [a, b) and [b, c) moved, among the points within
// `window` degrees of the seam, to the largest lasting step of the elevation
// from ring A's towards ring B's (medians of kStep points either side). Real
// rings' elevations drift with azimuth (beams start off-centre, so near
// surfaces lift them) by as much as two rings are apart, so only a local step
// tells them apart; one under half the rings' spacing leaves the boundary.
// ea, eb: the two rings' core elevations.
size_t refine_boundary(const Sweep& s, const std::vector<double>& rho, size_t a, size_t b, size_t c, double window,
                       float ea, float eb) {
  constexpr size_t kStep = kMaxSpan;
  if (!(std::fabs(ea - eb) > 0.f)) return b;  // NaN or equal: no evidence
  const float sign = eb > ea ? 1.f : -1.f;
  size_t lo = b, hi = b;
  while (lo > a + 1 && rho[lo - 1] > 360.0 - window) --lo;
  while (hi + 1 < c && rho[hi] < window) ++hi;
  size_t best = b;
  bool found = false;
  float best_step = 0.5f * std::fabs(eb - ea);
  // Medians of the whole kStep spans starting at lo - kStep .. hi, each
  // needed twice (left of one j, right of another).
  const size_t first = lo >= a + kStep ? lo - kStep : a;
  std::vector<float> med;
  for (size_t i = first; i <= hi && i + kStep <= c; ++i) med.push_back(span_elevation(s, i, i + kStep));
  auto full_span = [&](size_t i) { return i >= first && i - first < med.size(); };
  for (size_t j = lo; j <= hi; ++j) {
    const size_t l = j >= a + kStep ? j - kStep : a;
    const float left = full_span(l) && j - l == kStep ? med[l - first] : span_elevation(s, l, j);
    const float right = full_span(j) ? med[j - first] : span_elevation(s, j, std::min(c, j + kStep));
    const float step = sign * (right - left);
    if (step > best_step) best_step = step, best = j, found = true;
  }
  return found ? sharpen(s, a, best, c) : b;
}

// Whether moving a boundary from b to b2 left both rings' cores as they were.
bool core_unchanged(const std::vector<double>& rho, size_t b, size_t b2, double window) {
  for (size_t i = std::min(b, b2); i < std::max(b, b2); ++i)
    if (rho[i] >= window && rho[i] <= 360.0 - window) return false;
  return true;
}

// Each boundary refined in turn; a ring's core elevation is computed once
// and carried to the next boundary unless the refinement moved core points.
void refine_boundaries(const Sweep& s, const std::vector<double>& rho, std::vector<size_t>& starts, double window) {
  if (starts.size() < 3) return;
  float ea = core_elevation(s, rho, starts[0], starts[1], window);
  for (size_t k = 1; k + 1 < starts.size(); ++k) {
    const size_t b = starts[k];
    const float eb = core_elevation(s, rho, b, starts[k + 1], window);
    starts[k] = refine_boundary(s, rho, starts[k - 1], b, starts[k + 1], window, ea, eb);
    ea = core_unchanged(rho, b, starts[k], window) ? eb : core_elevation(s, rho, starts[k], starts[k + 1], window);
  }
}

}  // namespace

RingOrder rings_from_order(const PointCloud& cloud, const RingOrderOptions& opt) {
  RingOrder out;
  const Sweep s = sweep_of(cloud, opt.per_point);
  const int dir = rotation(s.azimuth);
  if (s.index.size() < 2 || dir == 0) return out;
  // The seam: halfway between where the last ring ends and the first one
  // starts. Rings' seams differ by some degrees (and occlusions hide them):
  // each boundary is then refined within that arc and 5 degrees around it.
  const double first = s.azimuth.front(), last = s.azimuth.back();
  const double arc = wrap180(dir * (first - last)), seam = last + dir * arc / 2;
  std::vector<double> rho(s.azimuth.size());
  for (size_t i = 0; i < rho.size(); ++i) rho[i] = mod360(dir * (s.azimuth[i] - seam));
  std::vector<size_t> starts = seam_jumps(rho, opt.min_jump_deg);
  starts.push_back(rho.size());
  out.rings = int(starts.size()) - 1;
  out.ring_major = out.rings >= 2 && out.rings <= opt.max_rings &&
                   double(s.index.size()) / out.rings >= opt.min_points_per_ring;
  if (!opt.per_point) return out;
  const double window = std::min(90.0, std::fabs(arc) / 2 + 5.0);
  refine_boundaries(s, rho, starts, window);
  for (int k = 0; opt.elevations && k < out.rings; ++k)
    out.elevation.push_back(span_median(s, starts[size_t(k)], starts[size_t(k) + 1]));
  out.ring.assign(cloud.size(), 0);
  size_t next = 0;  // sweep point
  int ring = 0;
  for (size_t i = 0; i < cloud.size(); ++i) {
    if (next < s.index.size() && s.index[next] == i) {
      while (ring + 1 < out.rings && next >= starts[size_t(ring) + 1]) ++ring;
      ++next;
    }
    out.ring[i] = ring;
  }
  return out;
}

namespace {

// The largest ring value; DataError naming the first point whose ring is
// outside 0..65535. One pass the compiler vectorizes, the search only on failure.
size_t checked_max_ring(const std::vector<int>& ring) {
  int lo = 0, hi = 0;
  for (const int r : ring) lo = std::min(lo, r), hi = std::max(hi, r);
  if (lo < 0 || hi > 65535) {
    const size_t i = size_t(std::find_if(ring.begin(), ring.end(), [](int r) { return r < 0 || r > 65535; }) - ring.begin());
    throw DataError("point " + std::to_string(i) + " has ring " + std::to_string(ring[i]) + ", outside 0..65535");
  }
  return size_t(hi);
}

TULIP_CLONES
void returns_of(const Point* q, size_t n, uint8_t* ret) {
  for (size_t i = 0; i < n; ++i) ret[i] = has_return(q[i]);
}

// Distinct ring values with a return (a full scan needs only their count).
int rings_with_returns(const PointCloud& cloud, const std::vector<int>& ring) {
  check_ring_field(cloud, ring);
  std::vector<uint8_t> ret(cloud.size()), seen(checked_max_ring(ring) + 1, 0);
  returns_of(cloud.points.data(), cloud.size(), ret.data());
  for (size_t i = 0; i < cloud.size(); ++i) seen[size_t(ring[i])] |= ret[i];
  return int(std::count(seen.begin(), seen.end(), uint8_t(1)));
}

}  // namespace

std::vector<float> ring_elevations(const PointCloud& cloud, const std::vector<int>& ring) {
  check_ring_field(cloud, ring);
  std::vector<std::vector<float>> per(checked_max_ring(ring) + 1);
  for (size_t i = 0; i < cloud.size(); ++i)
    if (has_return(cloud.points[i])) per[size_t(ring[i])].push_back(elevation_deg(cloud.points[i]));
  std::vector<float> med(per.size());
  for (size_t r = 0; r < per.size(); ++r) med[r] = median_of(std::move(per[r]));
  return med;
}

std::vector<int> rows_nearest_elevation(const std::vector<float>& elev, const SensorProfile& low) {
  std::vector<int> row(elev.size(), -1);
  std::vector<float> best(size_t(low.rows), INFINITY);
  std::vector<int> owner(size_t(low.rows), -1);
  for (size_t k = 0; k < elev.size(); ++k) {
    if (!std::isfinite(elev[k])) continue;
    int r = 0;
    for (int i = 1; i < low.rows; ++i)
      if (std::fabs(low.elevation_of_row(i) - elev[k]) < std::fabs(low.elevation_of_row(r) - elev[k])) r = i;
    const float d = std::fabs(low.elevation_of_row(r) - elev[k]);
    const int next = r + 1 < low.rows ? r + 1 : r - 1;
    if (next < 0 || d > 0.5f * std::fabs(low.elevation_of_row(r) - low.elevation_of_row(next))) continue;
    if (d >= best[size_t(r)]) continue;
    if (owner[size_t(r)] >= 0) row[size_t(owner[size_t(r)])] = -1;
    best[size_t(r)] = d, owner[size_t(r)] = int(k), row[k] = r;
  }
  return row;
}

namespace {

std::string grid_rows(const SensorProfile& low) {
  const int f = low.row_stride;
  return "rows 0, " + std::to_string(f) + ", ..., " + std::to_string((low.rows - 1) * f) + " of " +
         std::to_string(low.full_rows);
}

// A scan of low.rows rings: each ring on the row nearest its elevation.
LowResProjection rings_on_rows(const PointCloud& scan, const std::vector<int>& ids, const std::vector<float>& elev,
                               const SensorProfile& low, const std::string& kind) {
  LowResProjection out;
  ProjectOptions o;
  o.row_source = RowSource::Ring;
  o.ring_rows = rows_nearest_elevation(elev, low);
  if (&ids == &scan.ring) {
    out.image = project(scan, low, o, &out.stats);
  } else {
    PointCloud c = scan;
    c.ring = ids;
    out.image = project(c, low, o, &out.stats);
  }
  const int filled = int(std::count_if(o.ring_rows.begin(), o.ring_rows.end(), [](int r) { return r >= 0; }));
  out.rows_from = kind + ": " + std::to_string(low.rows) + " rings, each on the row of " + grid_rows(low) +
                  " nearest its elevation (" + std::to_string(filled) + " rows filled)";
  return out;
}

// A full scan of n rings: rows 0, f, 2f, ... of the full grid, by ring field
// for ring profiles, else by elevation.
LowResProjection full_scan_rows(const PointCloud& scan, int n, const SensorProfile& low, const std::string& kind) {
  LowResProjection out;
  ProjectOptions o;
  o.row_source = scan.has_ring() && low.row_source == RowSource::Ring ? RowSource::Ring : RowSource::Elevation;
  out.image = project(scan, low, o, &out.stats);
  out.rings = n;
  out.rows_from = std::string(row_source_name(out.stats.rows_from)) + " (a full scan of " + std::to_string(n) +
                  " rings, " + kind + "): " + grid_rows(low) + " kept";
  return out;
}

}  // namespace

LowResProjection project_low_res(const PointCloud& scan, const SensorProfile& low) {
  const bool ouster_frame = low.model == BeamModel::Ouster && !scan.has_ring() &&
                            (scan.size() == size_t(low.full_rows) * low.cols || scan.size() == size_t(low.rows) * low.cols);
  RingOrder order;
  // Each point's ring and the rings' elevations are needed only for a scan of
  // low.rows rings: asked for up front when the scan is that small; a larger
  // one is most likely a full scan, for which the count is enough (a large
  // scan of low.rows rings, as dual returns give, is then recovered in full).
  RingOrderOptions ro;
  ro.per_point = ro.elevations = scan.size() <= 2 * size_t(low.rows) * size_t(low.cols);
  if (!scan.has_ring() && !ouster_frame) {
    order = rings_from_order(scan, ro);
    if (!ro.per_point && order.ring_major && order.rings == low.rows) order = rings_from_order(scan);
  }
  if (!scan.has_ring() && !order.ring_major) {
    LowResProjection out;
    out.image = project(scan, low, &out.stats);
    out.rows_from = std::string(row_source_name(out.stats.rows_from)) +
                    (ouster_frame ? " (a whole staggered frame)" : " (no ring field, and the points are not stored ring by ring)");
    return out;
  }
  const std::vector<int>& ids = scan.has_ring() ? scan.ring : order.ring;
  const std::string kind = scan.has_ring() ? "ring field" : "ring order (azimuth wrap-arounds)";
  // A recovered ring always has a return.
  const int n = scan.has_ring() ? rings_with_returns(scan, ids) : order.rings;
  if (n == low.rows) {
    const std::vector<float> elev = scan.has_ring() ? ring_elevations(scan, ids) : order.elevation;
    LowResProjection out = rings_on_rows(scan, ids, elev, low, kind);
    out.rings = n;
    return out;
  }
  // A full scan (a few of its beams may see nothing): the grid's own rows 0, f, 2f, ...
  if (n <= low.full_rows && 8 * n >= 7 * low.full_rows) return full_scan_rows(scan, n, low, kind);
  throw DataError("the scan has " + std::to_string(n) + " rings (" + kind + "); profile " + low.name + " places " +
                  std::to_string(low.rows) + " (one per low-res row: " + grid_rows(low) + ") or a full scan of " +
                  std::to_string(low.full_rows));
}

}  // namespace tulip
