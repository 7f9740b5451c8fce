#include "lidar/projection.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>

#include "util/error.h"

namespace tulip {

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

void fill_table(BeamTable& t, const SensorProfile& p) {
  const int H = p.rows, W = p.cols;
  t.cv.resize(H);
  t.sv.resize(H);
  t.shift.resize(H);
  t.ax.assign(W, 0.f);
  t.ay.assign(W, 0.f);
  t.ox.assign(W, 0.f);
  t.oy.assign(W, 0.f);
  for (int v = 0; v < H; ++v) {
    const float deg = p.elevation_of_row(v);
    t.shift[v] = p.shift_of_row(v);
    if (p.model == BeamModel::Kitti) {  // degrees /180*pi in float32 (SPEC §5)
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

bool finite(const Point& q) { return std::isfinite(q.x) && std::isfinite(q.y) && std::isfinite(q.z); }

// The reference's KITTI raw-.bin rule (SPEC §1). Its angles are computed in
// float64 and stored as float32 degrees, the bin arithmetic is float32; any
// other mix moves points across column edges (checked on the fixture).
// Returns the full-grid row (or -1) and sets col and range.
inline int kitti_pixel_exact(const Point& q, const SensorProfile& p, int& col) {
  const int W = p.cols;
  const float res_y = static_cast<float>(26.8 / (p.full_rows - 1)), res_x = static_cast<float>(360.0 / W);
  const double x = q.x, y = q.y, z = q.z;
  const float va = static_cast<float>(std::atan2(z, std::sqrt(x * x + y * y)) * 180.0 / kPi);
  const float rowf = std::nearbyint((va + 24.8f) / res_y);  // half to even, as numpy.round
  const float ha = static_cast<float>(std::atan2(x, y) * 180.0 / kPi);
  col = -static_cast<int>(std::trunc((ha - 90.f) / res_x)) + W / 2;
  if (col >= W) col -= W;
  if (!(rowf >= 0.f && rowf < float(p.full_rows)) || col < 0 || col >= W) return -1;
  return static_cast<int>(rowf);
}

// atan2 to ~1e-5 rad (odd minimax polynomial on [0, 1] + octant folding).
inline float fast_atan2(float y, float x) {
  const float ax = std::fabs(x), ay = std::fabs(y);
  const float mx = std::max(ax, ay), mn = std::min(ax, ay);
  const float t = mx > 0.f ? mn / mx : 0.f, t2 = t * t;
  float r = t * (0.99997726f + t2 * (-0.33262347f + t2 * (0.19354346f + t2 * (-0.11643287f + t2 * (0.05265332f + t2 * -0.01172120f)))));
  if (ay > ax) r = 1.57079637f - r;
  if (x < 0.f) r = 3.14159274f - r;
  return y < 0.f ? -r : r;
}

// The same bins from a fast approximate angle; points whose bin coordinate
// lies within kEdge of a bin edge (a few percent) take the exact path, so the
// result is always the exact rule's.
inline int kitti_pixel(const Point& q, const SensorProfile& p, int& col, float& range) {
  constexpr float kEdge = 0.02f;  // in bins; the approximation errs by < 1e-3 bins
  const float xy2 = q.x * q.x + q.y * q.y;
  range = std::sqrt(xy2 + q.z * q.z);
  const int W = p.cols;
  const float to_deg = 180.f / kPiF;
  const float rowc = (fast_atan2(q.z, std::sqrt(xy2)) * to_deg + 24.8f) * (float(p.full_rows - 1) / 26.8f);
  const float colc = (fast_atan2(q.x, q.y) * to_deg - 90.f) * (float(W) / 360.f);
  const float rf = rowc - std::floor(rowc), cf = colc - std::floor(colc);
  if (std::fabs(rf - 0.5f) < kEdge || cf < kEdge || cf > 1.f - kEdge || !(std::fabs(rowc) < 1e6f))
    return kitti_pixel_exact(q, p, col);
  const int row = int(std::floor(rowc + 0.5f));
  col = -int(std::trunc(colc)) + W / 2;
  if (col >= W) col -= W;
  if (row < 0 || row >= p.full_rows || col < 0 || col >= W) return -1;
  return row;
}

// Nearest beam by elevation and the column of that profile's unprojection.
inline int geometric_pixel(const Point& q, const SensorProfile& p, const BeamTable& t, int& col, float& range) {
  const int W = p.cols;
  const double xy = std::sqrt(double(q.x) * q.x + double(q.y) * q.y);
  const float deg = static_cast<float>(std::atan2(double(q.z), xy) * 180.0 / kPi);
  range = static_cast<float>(std::sqrt(xy * xy + double(q.z) * q.z));
  double c;
  if (p.model == BeamModel::Carla) {  // h = atan2(x, y), column j at -180 + j*360/W
    c = (std::atan2(double(q.x), double(q.y)) * 180.0 / kPi + 180.0) * W / 360.0;
  } else {  // Eq. 1
    c = W / 2.0 - W * std::atan2(double(q.y), double(q.x)) / (2 * kPi);
  }
  col = static_cast<int>(std::lround(c)) % W;
  if (col < 0) col += W;
  return nearest_row(t.full_elev, deg);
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
                    " for this low-res grid), got " + std::to_string(n));
  RangeImage img(H, W);
  const float o = p.origin_offset_m, z0 = p.sensor_z_m;
  for (int v = 0; v < H; ++v) {
    const int src_row = full ? v * p.row_stride : v;
    const int s = t.shift[v];
    for (int u = 0; u < W; ++u) {
      const Point& q = cloud.points[size_t(src_row) * W + (u + W - s) % W];
      if (!finite(q)) {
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

}  // namespace

RangeImage project(const PointCloud& cloud, const SensorProfile& p, ProjectStats* stats) {
  const auto tp = beam_table(p);
  const BeamTable& t = *tp;
  ProjectStats st;
  st.input = cloud.size();
  RangeImage img;
  if (p.model == BeamModel::Ouster) {
    img = project_ouster(cloud, p, t, st);
  } else {
    img = RangeImage(p.rows, p.cols);
    std::vector<char> written(img.size(), 0);
    for (const Point& q : cloud.points) {
      if (!finite(q)) {
        ++st.non_finite;
        continue;
      }
      int col;
      float range;
      const int full_row = p.model == BeamModel::Kitti ? kitti_pixel(q, p, col, range) : geometric_pixel(q, p, t, col, range);
      if (full_row < 0 || full_row % p.row_stride != 0 || full_row / p.row_stride >= p.rows) {
        ++st.out_of_view;
        continue;
      }
      store(img, written, st, size_t(full_row / p.row_stride) * p.cols + col, range, q.intensity, p);
    }
  }
  if (stats) *stats = st;
  return img;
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
