#include "lidar/projection.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>
#include <vector>

#include "lidar/fast_angles.h"
#include "util/error.h"
#include "util/simd.h"

namespace tulip {

namespace {

float bits_to_float(uint32_t u) {
  float f;
  std::memcpy(&f, &u, 4);
  return f;
}

// numpy's AVX-512 kernel runs on |x|, |y| within [2^-125, 2^123); zeros,
// infinities and NaNs go to an exact slow path, as std::atan2 here.
bool svml_fast_range(float v) {
  uint32_t b;
  std::memcpy(&b, &v, 4);
  b &= 0x7fffffffu;
  return b >= 0x01000000u && b < 0x7D000000u;
}

}  // namespace

// Intel's SVML atan2f16 (BSD-3), scalar: reduce to s = min/max of |y|, |x|
// (negated for the pi/2 branch), atan(s) = s * P(s^2) with the kernel's
// coefficients in its fma order, then the quadrant. Its reciprocal estimate
// (rcp14) plus one Newton step gives the correctly rounded quotient, as here.
// Cloned per instruction set so std::fma is an instruction where the CPU has
// one (a libm call otherwise); fma rounds once either way, so every clone
// gives the same bits.
TULIP_CLONES
float reference_atan2f(float y, float x) {
  if (!svml_fast_range(x) || !svml_fast_range(y)) return std::atan2(y, x);
  static const float c[9] = {bits_to_float(993144000u),  bits_to_float(3162449457u), bits_to_float(1026278276u),
                             bits_to_float(3180885545u), bits_to_float(1037657204u), bits_to_float(3188810232u),
                             bits_to_float(1045215135u), bits_to_float(3198855753u), 1.f};
  const float pio2 = bits_to_float(0x3FC90FDBu), pi = bits_to_float(0x40490FDBu);
  const float ax = std::fabs(x), ay = std::fabs(y);
  const bool below = ay < ax;
  const float num = below ? ay : -ax, den = below ? ax : ay, base = below ? 0.f : pio2;
  const float r0 = 1.f / den;
  const float r1 = std::fma(std::fma(-den, r0, 1.f), r0, r0);
  const float q0 = r1 * num;
  const float s = std::fma(std::fma(-den, q0, num), r1, q0);
  const float s2 = s * s, s4 = s2 * s2;
  float a = std::fma(c[0], s4, c[2]), b = std::fma(c[1], s4, c[3]);
  a = std::fma(s4, a, c[4]);
  b = std::fma(s4, b, c[5]);
  a = std::fma(s4, a, c[6]);
  b = std::fma(s4, b, c[7]);
  a = std::fma(s4, a, c[8]);
  float r = std::fma(s, std::fma(s2, b, a), base);
  if (x < 0.f) r = -r + pi;
  return y < 0.f ? -r : r;
}

namespace {

constexpr float kPiF = 3.14159265358979323846f;
constexpr double kPi = 3.14159265358979323846;

// Every pixel's ray, separable: direction = (ax[u]*cv[v], ay[u]*cv[v], sv[v]),
// origin = (ox[u], oy[u], oz). The products are taken in float32 in the
// reference's order, so x = sin(h)*cos(v)*r matches it bit for bit.
struct BeamTable {
  std::vector<float> cv, sv;          // per image row
  std::vector<float> ax, ay, ox, oy;  // per column
  float oz = 0, off = 0;
  std::vector<int> shift;             // per image row (Ouster), else 0
  std::vector<float> full_elev;       // elevation (deg) of every full-grid row, for project()
};

// Each row's elevation cosine and sine, in the reference's precision per
// beam model, and its column shift.
void fill_rows(BeamTable& t, const SensorProfile& p) {
  const int H = p.rows;
  t.cv.resize(H);
  t.sv.resize(H);
  t.shift.resize(H);
  for (int v = 0; v < H; ++v) {
    const float deg = p.elevation_of_row(v);
    t.shift[v] = p.shift_of_row(v);
    if (p.model == BeamModel::Kitti) {  // degrees /180*pi in float32
      const float rad = deg / 180.f * kPiF;
      t.cv[v] = std::cos(rad);
      t.sv[v] = std::sin(rad);
    } else if (p.model == BeamModel::Carla) {  // numpy.deg2rad on float32
      const float rad = deg * (kPiF / 180.f);
      t.cv[v] = std::cos(rad);
      t.sv[v] = std::sin(rad);
    } else {
      const double rad = double(deg) * kPi / 180.0;
      t.cv[v] = static_cast<float>(std::cos(rad));
      t.sv[v] = static_cast<float>(std::sin(rad));
    }
  }
}

// Each column's azimuth direction (and the Ouster's beam origin offset).
void fill_columns(BeamTable& t, const SensorProfile& p) {
  const int W = p.cols;
  t.ax.assign(W, 0.f);
  t.ay.assign(W, 0.f);
  t.ox.assign(W, 0.f);
  t.oy.assign(W, 0.f);
  for (int u = 0; u < W; ++u) {
    switch (p.model) {
      case BeamModel::Kitti: {  // h = -(j + 1 - W/2) * 360/W + 90, float32
        const float h = -static_cast<float>(u + 1 - W / 2) * static_cast<float>(360.0 / W) + 90.f;
        const float rad = h / 180.f * kPiF;
        t.ax[u] = std::sin(rad);
        t.ay[u] = std::cos(rad);
        break;
      }
      case BeamModel::Carla: {  // h = linspace(-180, 180, W, endpoint=False)
        const float h = static_cast<float>(-180.0 + u * (360.0 / W));
        const float rad = h * (kPiF / 180.f);
        t.ax[u] = std::sin(rad);
        t.ay[u] = std::cos(rad);
        break;
      }
      case BeamModel::Ouster: {  // encoder = 2pi - u*2pi/W; point = (-x', -y', z' + z0)
        const double enc = 2 * kPi - u * 2 * kPi / W;
        const double a = double(p.beam_azimuth_offset_deg) * kPi / 180.0;
        t.ax[u] = static_cast<float>(-std::cos(enc + a));
        t.ay[u] = static_cast<float>(-std::sin(enc + a));
        t.ox[u] = static_cast<float>(-double(p.origin_offset_m) * std::cos(enc));
        t.oy[u] = static_cast<float>(-double(p.origin_offset_m) * std::sin(enc));
        break;
      }
      case BeamModel::Uniform: {  // paper Eq. 1: u = W/2 - W*atan2(y, x)/(2pi)
        const double az = (W / 2.0 - u) * 2 * kPi / W;
        t.ax[u] = static_cast<float>(std::cos(az));
        t.ay[u] = static_cast<float>(std::sin(az));
        break;
      }
    }
  }
}

void fill_table(BeamTable& t, const SensorProfile& p) {
  fill_rows(t, p);
  fill_columns(t, p);
  if (p.model == BeamModel::Ouster) {
    t.oz = p.sensor_z_m;
    t.off = p.origin_offset_m;
  }
  t.full_elev.resize(p.full_rows);
  for (int i = 0; i < p.full_rows; ++i) t.full_elev[i] = p.elevation_of_full_row(i);
}

std::string table_key(const SensorProfile& p) {
  std::ostringstream k;
  k.precision(9);
  k << int(p.model) << '|' << p.rows << '|' << p.cols << '|' << p.row_stride << '|' << p.full_rows << '|'
    << p.fov_up_deg << '|' << p.fov_down_deg << '|' << p.beam_azimuth_offset_deg << '|' << p.origin_offset_m << '|'
    << p.sensor_z_m;
  for (float e : p.elevation_deg) k << ',' << e;
  k << '|';
  for (int s : p.pixel_shift) k << ',' << s;
  return k.str();
}

// Tables are built once per distinct geometry and shared between threads.
std::shared_ptr<const BeamTable> beam_table(const SensorProfile& p) {
  if (p.rows < 1 || p.cols < 1 || p.row_stride < 1 || p.rows * p.row_stride > p.full_rows)
    throw UsageError("profile " + p.name + " has an inconsistent size " + std::to_string(p.rows) + "x" +
                     std::to_string(p.cols) + " (stride " + std::to_string(p.row_stride) + ", full rows " +
                     std::to_string(p.full_rows) + ")");
  static std::mutex mu;
  static std::map<std::string, std::shared_ptr<const BeamTable>> cache;
  const std::string key = table_key(p);
  std::lock_guard<std::mutex> lock(mu);
  auto it = cache.find(key);
  if (it != cache.end()) return it->second;
  auto t = std::make_shared<BeamTable>();
  fill_table(*t, p);
  cache.emplace(key, t);
  return t;
}

inline size_t out_index(const BeamTable& t, int v, int u, int W) {
  const int s = t.shift[v];
  return size_t(v) * W + (s == 0 ? u : (u + W - s) % W);
}

// Calls emit(index, x, y, z, pixel) for every pixel of a range image given in
// units of `scale` metres.
template <class Emit>
void for_each_point(const float* range, float scale, const SensorProfile& p, Emit&& emit) {
  const auto tp = beam_table(p);
  const BeamTable& t = *tp;
  const int H = p.rows, W = p.cols;
  for (int v = 0; v < H; ++v) {
    const float cv = t.cv[v], sv = t.sv[v];
    const float* row = range + size_t(v) * W;
    for (int u = 0; u < W; ++u) {
      const float r = row[u] * scale - t.off;
      emit(out_index(t, v, u, W), t.ox[u] + r * (t.ax[u] * cv), t.oy[u] + r * (t.ay[u] * cv), t.oz + r * sv,
           size_t(v) * W + u);
    }
  }
}

// Nearest full-grid row to elevation `deg`, or -1 when more than half a row
// spacing outside the grid. `elev` is monotonic (either direction).
int nearest_row(const std::vector<float>& elev, float deg) {
  const int n = int(elev.size());
  if (n == 1) return 0;
  const bool asc = elev[0] < elev[n - 1];
  auto before = [&](float a, float b) { return asc ? a < b : a > b; };
  // First index whose elevation is not before deg.
  int lo = 0, hi = n;
  while (lo < hi) {
    const int mid = (lo + hi) / 2;
    if (before(elev[mid], deg)) lo = mid + 1;
    else hi = mid;
  }
  if (lo == 0) return std::fabs(deg - elev[0]) <= 0.5f * std::fabs(elev[1] - elev[0]) ? 0 : -1;
  if (lo == n)
    return std::fabs(deg - elev[n - 1]) <= 0.5f * std::fabs(elev[n - 1] - elev[n - 2]) ? n - 1 : -1;
  return std::fabs(deg - elev[lo - 1]) <= std::fabs(elev[lo] - deg) ? lo - 1 : lo;
}

// The reference's KITTI raw-.bin rule, in numpy's float32 arithmetic: every
// operation of the reference on its float32 arrays rounds to float32, arctan2
// included (reference_atan2f), and the degrees come from `* 180.0 / pi` in
// that order. Float64 angles put about one pixel per scan in the neighbouring
// column. (Built without FMA contraction, as x86-64's default: a fused x*x + y*y
// would round differently from numpy.)
inline float degrees_f32(float rad) {
  const float d = rad * 180.f;
  return d / kPiF;
}

inline int kitti_col_exact(const Point& q, int W) {
  const float ha = degrees_f32(reference_atan2f(q.x, q.y));
  int col = -static_cast<int>(std::trunc((ha - 90.f) / static_cast<float>(360.0 / W))) + W / 2;  // np.int_ truncates
  if (col >= W) col -= W;
  return col >= 0 && col < W ? col : -1;
}

// The full-grid row, or -1 outside the grid.
inline int kitti_row_exact(const Point& q, const SensorProfile& p) {
  const float res_y = static_cast<float>(26.8 / (p.full_rows - 1));
  const float xy = std::sqrt(q.x * q.x + q.y * q.y);
  const float va = degrees_f32(reference_atan2f(q.z, xy));
  const float rowf = std::nearbyint((va + 24.8f) / res_y);  // half to even, as numpy.round
  return rowf >= 0.f && rowf < float(p.full_rows) ? static_cast<int>(rowf) : -1;
}

// The same bins from a fast approximate angle; points whose bin coordinate
// lies within kEdge of a bin edge (a few percent) take the exact path, so the
// result is always the exact rule's.
constexpr float kEdge = 0.02f;  // in bins; the approximation errs by < 1e-3 bins

// kNearEdge: the exact rule decides (within kEdge of a bin edge, or not
// finite). Bitwise | and & on ints below: branches (|| &&) would stop loops
// over these from vectorizing.
constexpr int kNearEdge = -2;

__attribute__((always_inline)) inline int kitti_fast_col(const Point& q, int W) {
  const float colc = (fast_atan2(q.x, q.y) * (180.f / kPiF) - 90.f) * (float(W) / 360.f);
  const float cf = colc - std::floor(colc);
  const int exact = int(cf < kEdge) | int(cf > 1.f - kEdge) | int(!(std::fabs(colc) < 1e6f));
  int col = -int(std::trunc(exact ? 0.f : colc)) + W / 2;
  col = col >= W ? col - W : col;
  return exact ? kNearEdge : (int(col >= 0) & int(col < W)) ? col : -1;
}

__attribute__((always_inline)) inline int kitti_fast_row(const Point& q, int full_rows) {
  const float xy = std::sqrt(q.x * q.x + q.y * q.y);
  const float rowc = (fast_atan2(q.z, xy) * (180.f / kPiF) + 24.8f) * (float(full_rows - 1) / 26.8f);
  const float rf = rowc - std::floor(rowc);
  const int exact = int(std::fabs(rf - 0.5f) < kEdge) | int(!(std::fabs(rowc) < 1e6f));
  const int row = int(std::floor((exact ? 0.f : rowc) + 0.5f));
  return exact ? kNearEdge : (int(row >= 0) & int(row < full_rows)) ? row : -1;
}

// Fast full-grid rows (or kNearEdge) of every point, in one pass the compiler
// vectorizes.
TULIP_CLONES
void kitti_fast_rows(const Point* q, size_t n, int full_rows, int* row) {
  for (size_t i = 0; i < n; ++i) row[i] = kitti_fast_row(q[i], full_rows);
}

// Fast columns (or kNearEdge) and float32 ranges of the points, the same way.
// (The library is built without FMA contraction, clones included: ranges as
// the reference.)
TULIP_CLONES
void kitti_fast_cols(const Point* q, size_t n, int W, int* col, float* range) {
  for (size_t i = 0; i < n; ++i) {
    range[i] = std::sqrt(q[i].x * q[i].x + q[i].y * q[i].y + q[i].z * q[i].z);
    col[i] = kitti_fast_col(q[i], W);
  }
}

// Column of the profile's unprojection nearest to the point's azimuth
// (carla: h = atan2(x, y) from -180; custom: Eq. 1).
inline int geometric_column(const Point& q, const SensorProfile& p) {
  const int W = p.cols;
  double c;
  if (p.model == BeamModel::Carla) {
    c = (std::atan2(double(q.x), double(q.y)) * 180.0 / kPi + 180.0) * W / 360.0;
  } else {
    c = W / 2.0 - W * std::atan2(double(q.y), double(q.x)) / (2 * kPi);
  }
  int col = static_cast<int>(std::lround(c)) % W;
  return col < 0 ? col + W : col;
}

// The Ouster model inverted: the point (-x', -y') looks along encoder + a
// from an origin o*(cos e, sin e); one refinement of e removes that offset.
inline int ouster_column(const Point& q, const SensorProfile& p) {
  const double a = double(p.beam_azimuth_offset_deg) * kPi / 180.0, o = p.origin_offset_m;
  const double x = -double(q.x), y = -double(q.y);
  double e = std::atan2(y, x) - a;
  e = std::atan2(y - o * std::sin(e), x - o * std::cos(e)) - a;
  const double u = (2 * kPi - e) * p.cols / (2 * kPi);
  int col = static_cast<int>(std::lround(u)) % p.cols;
  return col < 0 ? col + p.cols : col;
}

// Elevation (degrees) of the point seen from the beams' origin, and its range
// as the profile measures it.
inline float point_elevation(const Point& q, const SensorProfile& p, float& range) {
  const double xy = std::sqrt(double(q.x) * q.x + double(q.y) * q.y);
  if (p.model == BeamModel::Ouster) {
    const double a = xy - p.origin_offset_m, b = double(q.z) - p.sensor_z_m;
    range = static_cast<float>(std::sqrt(a * a + b * b) + p.origin_offset_m);
    return static_cast<float>(std::atan2(b, a) * 180.0 / kPi);
  }
  range = static_cast<float>(std::sqrt(xy * xy + double(q.z) * q.z));
  return static_cast<float>(std::atan2(double(q.z), xy) * 180.0 / kPi);
}

void store(RangeImage& img, std::vector<char>& written, ProjectStats& st, size_t pix, float range, float intensity,
           const SensorProfile& p) {
  if ((p.clip_range > 0.f && range > p.clip_range) || range < p.clip_min_range) range = 0.f;
  if (written[pix]) ++st.overwritten;
  written[pix] = 1;
  img.range[pix] = range;
  img.intensity[pix] = intensity;
  ++st.projected;
}

RangeImage project_ouster(const PointCloud& cloud, const SensorProfile& p, const BeamTable& t, ProjectStats& st) {
  const int H = p.rows, W = p.cols;
  const size_t n = cloud.size();
  const bool full = n == size_t(p.full_rows) * W;
  if (!full && n != size_t(H) * W)
    throw DataError("an Ouster scan for profile " + p.name + " needs " + std::to_string(size_t(p.full_rows) * W) +
                    " points in the sensor's staggered order (or " + std::to_string(size_t(H) * W) +
                    " for this low-res grid), got " + std::to_string(n) +
                    (cloud.has_ring() ? "" : " and no ring field to place them by"));
  RangeImage img(H, W);
  const float o = p.origin_offset_m, z0 = p.sensor_z_m;
  for (int v = 0; v < H; ++v) {
    const int src_row = full ? v * p.row_stride : v;
    const int s = t.shift[v];
    for (int u = 0; u < W; ++u) {
      const Point& q = cloud.points[size_t(src_row) * W + (u + W - s) % W];
      if (!finite_xyz(q)) {
        ++st.non_finite;
        continue;
      }
      float range = 0.f;
      if (q.x != 0.f || q.y != 0.f || q.z != 0.f) {  // (0,0,0): the sensor's "no return"
        const float a = std::sqrt(q.x * q.x + q.y * q.y) - o, b = q.z - z0;
        range = std::sqrt(a * a + b * b) + o;
      }
      const size_t pix = size_t(v) * W + u;
      img.range[pix] = range;
      img.intensity[pix] = q.intensity;
      ++st.projected;
    }
  }
  if (full) st.out_of_view = n - size_t(H) * W;
  return img;
}

// Where the rows come from for this cloud: the asked source, or the
// profile's; an Ouster profile's whole staggered frame without ring field
// goes by point order, a partial one with ring field by ring.
RowSource resolve_rows(const PointCloud& c, const SensorProfile& p, const ProjectOptions& opt) {
  const RowSource asked = opt.row_source.value_or(p.row_source);
  const size_t frame = size_t(p.full_rows) * p.cols, low_frame = size_t(p.rows) * p.cols;
  const bool whole = c.size() == frame || c.size() == low_frame;
  if (asked == RowSource::PointOrder) {
    if (p.model != BeamModel::Ouster)
      throw UsageError("profile " + p.name + " has no point order for rows (only Ouster profiles do)");
    return !whole && c.has_ring() && !opt.row_source ? RowSource::Ring : RowSource::PointOrder;
  }
  if (asked == RowSource::Ring && !c.has_ring()) {
    if (p.model == BeamModel::Ouster && whole && !opt.row_source) return RowSource::PointOrder;
    throw DataError("the cloud has no ring field, and profile " + p.name + " takes rows from it (" +
                    (p.sensor.empty() ? p.name : p.sensor) + "); give a cloud with a ring per point, or rows by elevation");
  }
  return asked;
}

// Image row of `ring` (or -1: not on this grid); DataError when the ring is
// not one of the sensor's (or of ring_rows).
int ring_row(int ring, size_t index, const SensorProfile& p, const std::vector<int>& ring_rows) {
  if (!ring_rows.empty()) {
    if (ring < 0 || size_t(ring) >= ring_rows.size())
      throw DataError("point " + std::to_string(index) + " has ring " + std::to_string(ring) + ", outside the " +
                      std::to_string(ring_rows.size()) + " rings given for profile " + p.name);
    return ring_rows[size_t(ring)] < p.rows ? ring_rows[size_t(ring)] : -1;
  }
  const int full = p.full_row_of_ring(ring);
  if (full < 0)
    throw DataError("point " + std::to_string(index) + " has ring " + std::to_string(ring) + ", outside 0.." +
                    std::to_string(p.full_rows - 1) + " of profile " + p.name);
  return full % p.row_stride == 0 ? full / p.row_stride : -1;
}

inline float point_range(const Point& q, const SensorProfile& p) {
  if (p.model == BeamModel::Kitti) return std::sqrt(q.x * q.x + q.y * q.y + q.z * q.z);  // float32, as the reference
  float range;
  point_elevation(q, p, range);
  return range;
}

// The finite points whose row is on the image (row >= 0), in cloud order,
// with their rows; the others are counted in `st`. Columns and ranges are
// then worked out for these alone: a full scan keeps one ring in row_stride.
struct OnGrid {
  std::vector<Point> points;
  std::vector<int> row;
};

// Points with x, y, z finite, and of those the ones on a row (row >= 0).
struct GridCounts {
  size_t finite = 0, kept = 0;
};

TULIP_CLONES
GridCounts count_on_grid(const Point* q, const int* row, size_t n) {
  size_t finite = 0, kept = 0;
  for (size_t i = 0; i < n; ++i) {
    const size_t fin = finite_xyz(q[i]);
    finite += fin;
    kept += fin & size_t(row[i] >= 0);
  }
  return {finite, kept};
}

OnGrid on_grid(const PointCloud& cloud, const std::vector<int>& row, ProjectStats& st) {
  const size_t n = cloud.size();
  const Point* q = cloud.points.data();
  const GridCounts c = count_on_grid(q, row.data(), n);  // first, so the copies below never regrow
  st.non_finite += n - c.finite;
  st.out_of_view += c.finite - c.kept;
  OnGrid g;
  g.points.reserve(c.kept);
  g.row.reserve(c.kept);
  for (size_t i = 0; i < n; ++i)
    if (row[i] >= 0 && finite_xyz(q[i])) {
      g.points.push_back(q[i]);
      g.row.push_back(row[i]);
    }
  return g;
}

// The points of g into their pixels by the profile's column rule, in order
// (a later point wins a pixel).
void place(const OnGrid& g, const SensorProfile& p, RangeImage& img, ProjectStats& st) {
  const size_t m = g.points.size();
  std::vector<int> col(m);
  std::vector<float> range(m);
  if (p.model == BeamModel::Kitti) {
    kitti_fast_cols(g.points.data(), m, p.cols, col.data(), range.data());
    for (size_t k = 0; k < m; ++k)
      if (col[k] == kNearEdge) col[k] = kitti_col_exact(g.points[k], p.cols);
  } else {
    for (size_t k = 0; k < m; ++k) {
      col[k] = p.model == BeamModel::Ouster ? ouster_column(g.points[k], p) : geometric_column(g.points[k], p);
      range[k] = point_range(g.points[k], p);
    }
  }
  std::vector<char> written(img.size(), 0);
  for (size_t k = 0; k < m; ++k) {
    if (col[k] < 0) {
      ++st.out_of_view;
      continue;
    }
    store(img, written, st, size_t(g.row[k]) * p.cols + col[k], range[k], g.points[k].intensity, p);
  }
}

// Each point's image row from its ring (-1: not on this grid); ring_row's
// DataError for the first point whose ring is not one of the sensor's.
std::vector<int> rows_of_rings(const PointCloud& cloud, const SensorProfile& p, const std::vector<int>& ring_rows) {
  check_ring_field(cloud, cloud.ring);
  constexpr int kBad = -2;
  std::vector<int> table(ring_rows.empty() ? size_t(p.full_rows) : ring_rows.size());
  for (size_t r = 0; r < table.size(); ++r) table[r] = std::max(-1, ring_row(int(r), 0, p, ring_rows));
  std::vector<int> row(cloud.size());
  const int* ring = cloud.ring.data();
  const unsigned rings = unsigned(table.size());
  for (size_t i = 0; i < row.size(); ++i) row[i] = unsigned(ring[i]) < rings ? table[size_t(ring[i])] : kBad;
  const auto bad = std::find(row.begin(), row.end(), kBad);
  if (bad != row.end()) {
    const size_t i = size_t(bad - row.begin());
    ring_row(ring[i], i, p, ring_rows);  // throws, naming the point
  }
  return row;
}

// Full-grid rows to this image's: rows 0, f, 2f, ... kept, -1 elsewhere.
TULIP_CLONES
void grid_rows_of(int* row, size_t n, const int* grid, int full_rows) {
  for (size_t i = 0; i < n; ++i) row[i] = unsigned(row[i]) < unsigned(full_rows) ? grid[row[i]] : -1;
}

// Each point's image row from its elevation: rows 0, f, 2f, ... of the full
// grid kept, -1 elsewhere.
std::vector<int> rows_of_elevations(const PointCloud& cloud, const SensorProfile& p, const BeamTable& t) {
  const size_t n = cloud.size();
  std::vector<int> row(n);
  if (p.model == BeamModel::Kitti) {
    kitti_fast_rows(cloud.points.data(), n, p.full_rows, row.data());
    for (size_t i = 0; i < n; ++i)
      if (row[i] == kNearEdge) row[i] = finite_xyz(cloud.points[i]) ? kitti_row_exact(cloud.points[i], p) : -1;
  } else {
    float range;
    for (size_t i = 0; i < n; ++i) row[i] = nearest_row(t.full_elev, point_elevation(cloud.points[i], p, range));
  }
  std::vector<int> grid(size_t(p.full_rows), -1);
  for (int r = 0; r < p.rows && r * p.row_stride < p.full_rows; ++r) grid[size_t(r * p.row_stride)] = r;
  grid_rows_of(row.data(), n, grid.data(), p.full_rows);
  return row;
}

}  // namespace

RangeImage project(const PointCloud& cloud, const SensorProfile& p, const ProjectOptions& opt, ProjectStats* stats) {
  const auto tp = beam_table(p);
  const BeamTable& t = *tp;
  ProjectStats st;
  st.input = cloud.size();
  st.rows_from = resolve_rows(cloud, p, opt);
  RangeImage img;
  if (st.rows_from == RowSource::PointOrder) {
    img = project_ouster(cloud, p, t, st);
  } else {
    img = RangeImage(p.rows, p.cols);
    const std::vector<int> row = st.rows_from == RowSource::Ring ? rows_of_rings(cloud, p, opt.ring_rows)
                                                                 : rows_of_elevations(cloud, p, t);
    place(on_grid(cloud, row, st), p, img, st);
  }
  if (stats) *stats = st;
  return img;
}

RangeImage project(const PointCloud& cloud, const SensorProfile& p, ProjectStats* stats) {
  return project(cloud, p, ProjectOptions{}, stats);
}

PointCloud unproject(const RangeImage& image, const SensorProfile& p) {
  if (image.rows != p.rows || image.cols != p.cols)
    throw DataError("range image is " + std::to_string(image.rows) + "x" + std::to_string(image.cols) + " but profile " +
                    p.name + " is " + std::to_string(p.rows) + "x" + std::to_string(p.cols));
  PointCloud out;
  out.points.resize(image.size());
  out.has_intensity = true;
  for_each_point(image.range.data(), 1.f, p, [&](size_t i, float x, float y, float z, size_t pix) {
    Point& q = out.points[i];
    q.x = x;
    q.y = y;
    q.z = z;
    q.intensity = image.intensity.empty() ? 0.f : image.intensity[pix];
  });
  return out;
}

std::vector<float> unproject_normalized(const float* image, const SensorProfile& p) {
  std::vector<float> xyz(size_t(p.rows) * p.cols * 3);
  for_each_point(image, p.max_range, p, [&](size_t i, float x, float y, float z, size_t) {
    xyz[3 * i] = x;
    xyz[3 * i + 1] = y;
    xyz[3 * i + 2] = z;
  });
  return xyz;
}

BeamRay beam_ray(const SensorProfile& p, int row, int col) {
  if (row < 0 || row >= p.rows || col < 0 || col >= p.cols)
    throw UsageError("pixel (" + std::to_string(row) + ", " + std::to_string(col) + ") is outside profile " + p.name);
  const auto tp = beam_table(p);
  const BeamTable& t = *tp;
  BeamRay b;
  b.origin[0] = t.ox[col];
  b.origin[1] = t.oy[col];
  b.origin[2] = t.oz;
  b.direction[0] = t.ax[col] * t.cv[row];
  b.direction[1] = t.ay[col] * t.cv[row];
  b.direction[2] = t.sv[row];
  b.range_offset = t.off;
  return b;
}

}  // namespace tulip
