#include "sim/lasers.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace tulip {
namespace {

constexpr double kDeg = 180.0 / 3.14159265358979323846;

// Sums of a straight-line fit z = c + s * w.
struct LineFit {
  double n = 0, w = 0, z = 0, ww = 0, wz = 0;
  void add(double wi, double zi) { n += 1, w += wi, z += zi, ww += wi * wi, wz += wi * zi; }
  bool solve(double& c, double& s) const {
    const double det = n * ww - w * w;
    if (n < 2 || !(std::fabs(det) > 1e-9)) return false;
    s = (n * wz - w * z) / det, c = (z - s * w) / n;
    return true;
  }
};

struct RingPoints {
  std::vector<float> xy, z;
};

// One ring's cone: a plain fit, then refits on the points near the cone
// (a tolerance growing with distance, for the rare stray return).
Laser fit_ring(const RingPoints& r) {
  double c = 0, s = 0;
  for (int it = 0; it < 4; ++it) {
    LineFit f;
    for (size_t i = 0; i < r.xy.size(); ++i)
      if (it == 0 || std::fabs(r.z[i] - (c + s * r.xy[i])) < 0.05 + 0.002 * r.xy[i]) f.add(r.xy[i], r.z[i]);
    if (!f.solve(c, s)) return Laser{};
  }
  Laser l;
  l.elevation_deg = float(std::atan(s) * kDeg);
  l.z_offset_m = float(c);
  return l;
}

}  // namespace

std::vector<int> split_rings(const PointCloud& cloud) {
  if (cloud.has_ring()) return cloud.ring;
  std::vector<int> ring(cloud.size(), 0);
  int r = 0;
  double swept = 0, prev = 0;
  for (size_t i = 0; i < cloud.size(); ++i) {
    const Point& q = cloud.points[i];
    const double az = std::atan2(double(q.y), double(q.x)) * kDeg;
    if (i > 0) {
      // Counter-clockwise steps (a gap without returns included); a small
      // backward one is jitter.
      double step = std::fmod(az - prev + 720.0, 360.0);
      if (step > 350) step -= 360;
      // Passing azimuth 0 after most of a turn, or more than a turn past the
      // ring's first point (a ring that starts in a gap).
      const bool past_zero = std::fmod(prev + 360.0, 360.0) + step >= 360.0;
      if ((past_zero && swept + step > 270) || swept + step > 390)
        ++r, swept = 0;
      else
        swept += step;
    }
    prev = az;
    ring[i] = r;
  }
  return ring;
}

std::vector<Laser> fit_lasers(const std::vector<PointCloud>& clouds, int rings, float min_xy_m) {
  std::vector<RingPoints> pts(size_t(std::max(rings, 0)));
  for (const PointCloud& c : clouds) {
    const std::vector<int> ring = split_rings(c);
    for (size_t i = 0; i < c.size(); ++i) {
      if (ring[i] < 0 || ring[i] >= rings) continue;
      const Point& q = c.points[i];
      const float xy = std::sqrt(q.x * q.x + q.y * q.y);
      if (xy <= min_xy_m) continue;
      pts[size_t(ring[i])].xy.push_back(xy);
      pts[size_t(ring[i])].z.push_back(q.z);
    }
  }
  std::vector<Laser> out;
  for (const RingPoints& r : pts) out.push_back(fit_ring(r));
  return out;
}

bool LaserSensor::is_blocked(size_t laser, float az) const {
  if (laser >= blocked.size() || blocked[laser].empty()) return false;
  const int bins = 360 / kBlockedBinDeg;
  const int b = std::clamp(int(std::floor((az + 180.f) / kBlockedBinDeg)), 0, bins - 1);
  return blocked[laser][size_t(b)] == '#';
}

std::vector<std::string> fit_blocked(const std::vector<PointCloud>& clouds, int rings, int firings,
                                     int first_ring, float threshold) {
  const int bins = 360 / kBlockedBinDeg;
  const double expected = double(firings) / bins;
  std::vector<double> frac(size_t(std::max(rings, 0)) * bins, 0.0);
  for (const PointCloud& c : clouds) {
    std::vector<int> count(frac.size(), 0);
    const std::vector<int> ring = split_rings(c);
    for (size_t i = 0; i < c.size(); ++i) {
      if (ring[i] < first_ring || ring[i] >= rings) continue;
      const double az = std::atan2(double(c.points[i].y), double(c.points[i].x)) * kDeg;
      ++count[size_t(ring[i]) * bins + size_t(std::clamp(int((az + 180) / kBlockedBinDeg), 0, bins - 1))];
    }
    for (size_t k = 0; k < frac.size(); ++k)
      frac[k] += std::min(1.0, count[k] / expected) / double(clouds.size());
  }
  std::vector<std::string> out(size_t(std::max(rings, 0)));
  for (int k = std::max(first_ring, 0); k < rings; ++k) {
    out[size_t(k)].assign(size_t(bins), '.');
    for (int b = 0; b < bins; ++b)
      if (frac[size_t(k) * bins + b] < threshold) out[size_t(k)][size_t(b)] = '#';
  }
  return out;
}

std::string blocked_intervals(const std::string& mask) {
  std::string s;
  for (size_t b = 0; b < mask.size();) {
    if (mask[b] != '#') {
      ++b;
      continue;
    }
    size_t e = b;
    while (e < mask.size() && mask[e] == '#') ++e;
    s += (s.empty() ? "" : " ") + std::to_string(-180 + int(b) * kBlockedBinDeg) + ":" +
         std::to_string(-180 + int(e) * kBlockedBinDeg);
    b = e;
  }
  return s;
}

std::string blocked_mask(const std::string& intervals) {
  std::string mask(size_t(360 / kBlockedBinDeg), '.');
  std::istringstream in(intervals);
  int a, b;
  char colon;
  while (in >> a >> colon >> b)
    for (int d = a; d < b; d += kBlockedBinDeg)
      mask[size_t(std::clamp((d + 180) / kBlockedBinDeg, 0, int(mask.size()) - 1))] = '#';
  return mask;
}

namespace {

// Deciles 1..9 of a sample (empty: none).
std::vector<float> deciles(std::vector<float> v) {
  std::vector<float> q;
  if (v.size() < 20) return q;
  std::sort(v.begin(), v.end());
  for (int k = 1; k < 10; ++k) q.push_back(v[v.size() * size_t(k) / 10]);
  return q;
}

// Least-squares own = gain * reference + offset over the deciles above 0.
bool map_deciles(const std::vector<float>& ref, const std::vector<float>& own, float& gain, float& offset) {
  LineFit f;
  for (size_t k = 0; k < ref.size() && k < own.size(); ++k)
    if (own[k] > 0.f) f.add(ref[k], own[k]);
  double c, s;
  if (f.n < 3 || !f.solve(c, s)) return false;
  gain = float(s), offset = float(c);
  return true;
}

}  // namespace

void fit_intensity(const std::vector<PointCloud>& clouds, std::vector<Laser>& lasers) {
  const int rings = int(lasers.size());
  std::vector<std::vector<float>> near(lasers.size());
  for (const PointCloud& c : clouds) {
    const std::vector<int> ring = split_rings(c);
    for (size_t i = 0; i < c.size(); ++i) {
      const Point& q = c.points[i];
      if (ring[i] >= 0 && ring[i] < rings && q.x * q.x + q.y * q.y + q.z * q.z < 400.f)
        near[size_t(ring[i])].push_back(q.intensity);
    }
  }
  double sum_gain = 0, sum_offset = 0;
  for (int k = 0; k < rings; ++k) {
    std::vector<float> pool;
    for (int n : {k - 2, k - 1, k + 1, k + 2})
      if (n >= 0 && n < rings) pool.insert(pool.end(), near[size_t(n)].begin(), near[size_t(n)].end());
    Laser& l = lasers[size_t(k)];
    if (!map_deciles(deciles(pool), deciles(near[size_t(k)]), l.gain, l.offset)) l.gain = 1.f, l.offset = 0.f;
    sum_gain += l.gain, sum_offset += l.offset;
  }
  for (Laser& l : lasers) {  // relative to the average laser
    l.gain = float(l.gain * rings / sum_gain);
    l.offset = float(l.offset - sum_offset / rings);
  }
}

LaserSensor hdl64e_kitti() {
  // fit_lasers(the KITTI object benchmark's frames 000000-000005, 64), then
  // fit_intensity: the upper block's origins sit ~8 cm above the lower's;
  // steps of 0.27-0.44 deg (upper) and 0.32-0.64 deg (lower), uneven as the
  // real unit's calibration; {elevation, z offset, intensity gain, offset}.
  // clang-format off
  static const Laser table[64] = {
      {1.937f, 0.2091f, 1.245f, -0.010f}, {1.574f, 0.2086f, 0.825f, 0.077f}, {1.305f, 0.2083f, 0.695f, 0.093f},
      {0.872f, 0.2077f, 1.666f, -0.299f}, {0.579f, 0.2073f, 0.796f, 0.110f}, {0.181f, 0.2068f, 1.005f, -0.031f},
      {-0.089f, 0.2065f, 1.047f, 0.052f}, {-0.452f, 0.2060f, 1.048f, -0.032f}, {-0.803f, 0.2056f, 0.847f, 0.115f},
      {-1.201f, 0.2051f, 1.169f, -0.127f}, {-1.494f, 0.2048f, 1.081f, -0.044f}, {-1.833f, 0.2044f, 0.786f, 0.110f},
      {-2.208f, 0.2040f, 1.021f, 0.054f}, {-2.547f, 0.2036f, 1.178f, -0.045f}, {-2.874f, 0.2032f, 0.954f, -0.001f},
      {-3.236f, 0.2028f, 1.256f, -0.103f}, {-3.539f, 0.2025f, 1.221f, -0.081f}, {-3.936f, 0.2021f, 0.726f, 0.109f},
      {-4.216f, 0.2018f, 1.009f, 0.054f}, {-4.588f, 0.2014f, 1.358f, -0.147f}, {-4.914f, 0.2011f, 0.683f, 0.145f},
      {-5.251f, 0.2008f, 1.315f, -0.225f}, {-5.611f, 0.2005f, 0.928f, 0.054f}, {-5.958f, 0.2001f, 0.849f, 0.129f},
      {-6.329f, 0.1998f, 1.300f, -0.141f}, {-6.676f, 0.1995f, 1.034f, -0.017f}, {-6.999f, 0.1992f, 0.779f, 0.091f},
      {-7.287f, 0.1990f, 1.126f, -0.010f}, {-7.679f, 0.1986f, 1.008f, 0.013f}, {-8.058f, 0.1984f, 1.150f, -0.115f},
      {-8.310f, 0.1981f, 1.008f, 0.030f}, {-8.711f, 0.1978f, 0.835f, 0.084f}, {-9.026f, 0.1258f, 1.264f, -0.070f},
      {-9.574f, 0.1254f, 0.956f, 0.022f}, {-10.062f, 0.1250f, 0.749f, 0.128f}, {-10.471f, 0.1247f, 1.117f, -0.072f},
      {-10.957f, 0.1244f, 1.685f, -0.352f}, {-11.599f, 0.1240f, 0.633f, 0.130f}, {-12.115f, 0.1236f, 0.595f, 0.197f},
      {-12.562f, 0.1233f, 0.837f, 0.081f}, {-13.041f, 0.1229f, 0.857f, 0.021f}, {-13.485f, 0.1226f, 0.711f, 0.100f},
      {-14.048f, 0.1223f, 1.530f, -0.260f}, {-14.598f, 0.1219f, 0.765f, 0.099f}, {-15.189f, 0.1215f, 0.747f, 0.088f},
      {-15.657f, 0.1213f, 1.093f, -0.014f}, {-16.177f, 0.1209f, 0.888f, 0.065f}, {-16.554f, 0.1207f, 1.266f, -0.090f},
      {-17.188f, 0.1204f, 1.346f, -0.165f}, {-17.731f, 0.1200f, 0.457f, 0.199f}, {-18.323f, 0.1196f, 0.411f, 0.239f},
      {-18.798f, 0.1194f, 2.754f, -0.697f}, {-19.320f, 0.1191f, 0.606f, 0.136f}, {-19.736f, 0.1188f, 0.778f, 0.050f},
      {-20.223f, 0.1186f, 1.299f, -0.130f}, {-20.787f, 0.1182f, 0.803f, 0.062f}, {-21.316f, 0.1177f, 0.639f, 0.126f},
      {-21.935f, 0.1176f, 0.571f, 0.191f}, {-22.438f, 0.1174f, 0.999f, -0.055f}, {-22.857f, 0.1172f, 0.919f, -0.037f},
      {-23.323f, 0.1170f, 1.139f, -0.104f}, {-23.971f, 0.1166f, 0.799f, 0.092f}, {-24.507f, 0.1163f, 1.010f, 0.065f},
      {-25.002f, 0.1163f, 0.831f, 0.064f}};
  // clang-format on
  // fit_blocked(the same frames, 64, 2000, 32): the car's rear and bonnet,
  // its corners, and posts of the roof rack (rear, right) in the lowest beams.
  // clang-format off
  static const char* const blocked[32] = {
      "", "", "", "", "", "", "", "", "", "",
      "-162:-154 158:166",
      "-164:-156 154:164",
      "-162:-154 156:166",
      "-164:-156 154:164",
      "-162:-154 -62:-60 158:166",
      "-164:-158 -74:-66 156:162",
      "-162:-156 -76:-58 160:166",
      "-164:-158 -80:-62 158:164",
      "-162:-158 -78:-56 160:166",
      "-164:-160 -84:-62 158:164",
      "-180:-166 -162:-158 -80:-58 160:166 168:180",
      "-180:-160 -84:-62 156:180",
      "-180:-156 -78:-54 160:180",
      "-180:-158 -130:-128 -82:-60 128:130 156:180",
      "-180:-154 -130:-124 -78:-56 130:136 158:180",
      "-180:-156 -134:-126 -82:-62 -10:10 126:134 154:180",
      "-180:-152 -132:-122 -78:-56 -14:14 128:136 154:180",
      "-180:-154 -136:-126 -82:-66 -16:16 124:134 152:180",
      "-180:-150 -130:-122 -76:-62 -36:-32 -28:-24 -16:18 30:32 38:40 128:138 154:180",
      "-180:-152 -140:-138 -134:-126 -80:-70 -40:-34 -32:-28 -18:18 26:30 34:38 126:134 136:140 150:180",
      "-180:-148 -138:-134 -132:-124 -84:-82 -76:-68 -38:-32 -30:-26 -18:20 28:32 34:40 130:138 140:146 152:180",
      "-180:-148 -144:-138 -136:-126 -90:-88 -82:-76 -40:-28 -20:20 26:30 32:38 124:142 144:180"};
  // clang-format on
  LaserSensor s;
  s.lasers.assign(table, table + 64);
  s.firings = 2000;  // the median azimuth step within a ring, 0.18 deg
  s.blocked.assign(32, "");
  for (const char* b : blocked) s.blocked.push_back(*b ? blocked_mask(b) : "");
  return s;
}

LaserSensor laser_sensor(const SensorProfile& p) {
  if (p.model == BeamModel::Kitti) return hdl64e_kitti();
  return {};
}

}  // namespace tulip
