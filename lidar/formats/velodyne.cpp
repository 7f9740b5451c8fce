// Velodyne data packets -> revolutions.
#include "lidar/formats/velodyne.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

#include "lidar/fast_angles.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/simd.h"

namespace tulip {

namespace {

uint16_t le16(const uint8_t* p) { return uint16_t(p[0] | p[1] << 8); }
uint32_t le32(const uint8_t* p) { return uint32_t(le16(p)) | uint32_t(le16(p + 2)) << 16; }

constexpr double kPi = 3.14159265358979323846;
constexpr int kBlocks = 12, kBlockBytes = 100, kChannels = 32;
constexpr uint16_t kUpperBlock = 0xeeff, kLowerBlock = 0xddff;  // bytes FF EE / FF DD, little-endian
constexpr uint8_t kStrongest = 0x37, kLast = 0x38, kDual = 0x39;
constexpr double kHourUs = 3600e6;

// Firing timing from the manuals: a block's firings span `block_us`; VLP-16
// blocks hold two 16-laser sequences of `seq_us` each.
struct Spec {
  int lasers;
  int seqs;          // firing sequences per block
  double block_us;   // time between consecutive firings (blocks)
  double seq_us;
  uint8_t product;   // factory byte 2 (none on the HDL-64E, whose last bytes are status)
};

Spec spec_of(VelodyneModel m) {
  switch (m) {
    case VelodyneModel::Vlp16: return {16, 2, 110.592, 55.296, 0x22};
    case VelodyneModel::Vlp32c: return {32, 1, 55.296, 55.296, 0x28};
    case VelodyneModel::Hdl32e: return {32, 1, 46.08, 46.08, 0x21};
    case VelodyneModel::Hdl64e: return {64, 1, 48.0, 48.0, 0};  // nominal: upper + lower block fire together
  }
  return {};
}

// Time of channel `ch` within its firing sequence.
double channel_offset_us(VelodyneModel m, int ch) {
  switch (m) {
    case VelodyneModel::Vlp16: return (ch % 16) * 2.304;
    case VelodyneModel::Vlp32c: return (ch / 2) * 2.304;  // lasers fire in pairs
    case VelodyneModel::Hdl32e: return ch * 1.152;
    case VelodyneModel::Hdl64e: return 0;
  }
  return 0;
}

const std::vector<double> kVlp16Elev = {-15, 1, -13, 3, -11, 5, -9, 7, -7, 9, -5, 11, -3, 13, -1, 15};
const std::vector<double> kVlp32cElev = {-25,    -1,     -1.667, -15.639, -11.31, 0,      -0.667, -8.843,
                                         -7.254, 0.333,  -0.333, -6.148,  -5.333, 1.333,  0.667,  -4,
                                         -4.667, 1.667,  1,      -3.667,  -3.333, 3.333,  2.333,  -2.667,
                                         -3,     7,      4.667,  -2.333,  -2,     15,     10.333, -1.333};
const std::vector<double> kVlp32cAz = {1.4, -4.2, 1.4, -1.4, 1.4, -1.4, 4.2, -1.4, 1.4, -4.2, 1.4,
                                       -1.4, 4.2, -1.4, 4.2, -1.4, 1.4, -4.2, 1.4, -4.2, 4.2, -1.4,
                                       1.4, -1.4, 1.4, -1.4, 1.4, -4.2, 4.2, -1.4, 1.4, -1.4};
const std::vector<double> kHdl32eElev = {-30.67, -9.33,  -29.33, -8.00,  -28.00, -6.67,  -26.67, -5.33,
                                         -25.33, -4.00,  -24.00, -2.67,  -22.67, -1.33,  -21.33, 0.00,
                                         -20.00, 1.33,   -18.67, 2.67,   -17.33, 4.00,   -16.00, 5.33,
                                         -14.67, 6.67,   -13.33, 8.00,   -12.00, 9.33,   -10.67, 10.67};

void check_calibration(const VelodyneCalibration& c, int lasers, const std::string& path) {
  auto bad = [&](const std::string& field, const std::string& why) {
    return file_error(path, "calibration `" + field + "` " + why);
  };
  const size_t n = size_t(lasers);
  if (c.elevation_deg.size() != n)
    throw bad("elevation_deg", "has " + std::to_string(c.elevation_deg.size()) + " entries, expected " +
                                   std::to_string(n));
  if (c.azimuth_offset_deg.size() != n) throw bad("azimuth_offset_deg", "needs one entry per laser");
  if (c.distance_offset_m.size() != n) throw bad("distance_offset_m", "needs one entry per laser");
  for (double e : c.elevation_deg)
    if (!std::isfinite(e) || std::abs(e) > 90) throw bad("elevation_deg", "has an angle outside [-90, 90]");
  // Real corrections are a few degrees and centimetres; bounds keep every
  // decoded point finite whatever a file holds.
  for (size_t i = 0; i < n; ++i) {
    if (!(std::abs(c.azimuth_offset_deg[i]) <= 180)) throw bad("azimuth_offset_deg", "has an entry outside [-180, 180]");
    if (!(std::abs(c.distance_offset_m[i]) <= 10)) throw bad("distance_offset_m", "has an entry outside [-10, 10] m");
  }
  if (!(c.distance_unit_m > 0 && c.distance_unit_m < 1)) throw bad("distance_unit_m", "must be in (0, 1) m");
}

std::vector<double> json_numbers(const nlohmann::json& j, const char* key, size_t n, const std::string& path) {
  const auto& v = j[key];
  if (!v.is_array() || v.size() != n)
    throw file_error(path, std::string("calibration `") + key + "` must be an array of " + std::to_string(n) +
                               " numbers");
  std::vector<double> out;
  for (const auto& e : v) {
    if (!e.is_number()) throw file_error(path, std::string("calibration `") + key + "` has a non-number");
    out.push_back(e.get<double>());
  }
  return out;
}

}  // namespace

VelodyneModel velodyne_model_from_name(const std::string& name) {
  if (name == "vlp16") return VelodyneModel::Vlp16;
  if (name == "vlp32c") return VelodyneModel::Vlp32c;
  if (name == "hdl32" || name == "hdl32e") return VelodyneModel::Hdl32e;
  if (name == "hdl64" || name == "hdl64e") return VelodyneModel::Hdl64e;
  throw UsageError("unknown capture sensor '" + name + "' (expected vlp16, vlp32c, hdl32, hdl64 or pandar64)");
}

const char* velodyne_model_name(VelodyneModel m) {
  switch (m) {
    case VelodyneModel::Vlp16: return "VLP-16";
    case VelodyneModel::Vlp32c: return "VLP-32C";
    case VelodyneModel::Hdl32e: return "HDL-32E";
    case VelodyneModel::Hdl64e: return "HDL-64E";
  }
  return "?";
}

int velodyne_lasers(VelodyneModel m) { return spec_of(m).lasers; }

VelodyneCalibration velodyne_default_calibration(VelodyneModel m) {
  VelodyneCalibration c;
  const size_t n = size_t(velodyne_lasers(m));
  switch (m) {
    case VelodyneModel::Vlp16: c.elevation_deg = kVlp16Elev; break;
    case VelodyneModel::Vlp32c:
      c.elevation_deg = kVlp32cElev, c.azimuth_offset_deg = kVlp32cAz;
      c.distance_unit_m = 0.004;  // the VLP-32C reports 4 mm steps (VeloView / ROS calibration)
      break;
    case VelodyneModel::Hdl32e: c.elevation_deg = kHdl32eElev; break;
    case VelodyneModel::Hdl64e:
      for (int i = 0; i < 32; ++i) c.elevation_deg.push_back(2.0 - i / 3.0);
      for (int i = 0; i < 32; ++i) c.elevation_deg.push_back(-8.83 - i * 0.5);
      break;
  }
  c.azimuth_offset_deg.resize(n, 0.0);
  c.distance_offset_m.resize(n, 0.0);
  return c;
}

VelodyneCalibration read_velodyne_calibration(const std::string& path, VelodyneModel m) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(read_file(path));
  } catch (const nlohmann::json::exception& e) {
    throw file_error(path, std::string("not valid JSON: ") + e.what());
  }
  if (!j.is_object() || !j.contains("elevation_deg"))
    throw file_error(path, "calibration `elevation_deg` is missing");
  const size_t n = size_t(velodyne_lasers(m));
  VelodyneCalibration c = velodyne_default_calibration(m);
  c.elevation_deg = json_numbers(j, "elevation_deg", n, path);
  c.azimuth_offset_deg.assign(n, 0.0), c.distance_offset_m.assign(n, 0.0);
  if (j.contains("azimuth_offset_deg")) c.azimuth_offset_deg = json_numbers(j, "azimuth_offset_deg", n, path);
  if (j.contains("distance_offset_m")) c.distance_offset_m = json_numbers(j, "distance_offset_m", n, path);
  if (j.contains("distance_unit_m")) {
    if (!j["distance_unit_m"].is_number()) throw file_error(path, "calibration `distance_unit_m` is not a number");
    c.distance_unit_m = j["distance_unit_m"].get<double>();
  }
  check_calibration(c, int(n), path);
  return c;
}

// The blocks of one firing (HDL-64E: upper + lower; dual mode: the chosen echo).
struct VelodyneDecoder::Group {
  int firing = 0;
  int count = 0;
  int block[2] = {0, 0};  // byte offsets in the packet
  int laser_base[2] = {0, 0};
  double az = 0, rate = 0, t_us = 0;  // centidegrees, centidegrees per us, us from the packet time
};

namespace {

std::shared_ptr<const VelodyneTables> tables_of(VelodyneOptions opt) {
  auto t = std::make_shared<VelodyneTables>();
  const int n = velodyne_lasers(opt.model);
  if (opt.calibration.elevation_deg.empty()) opt.calibration = velodyne_default_calibration(opt.model);
  check_calibration(opt.calibration, n, "Velodyne calibration");
  const std::vector<double>& elev = opt.calibration.elevation_deg;
  t->ring_of = rings_by_elevation(elev);
  for (int l = 0; l < n; ++l) {
    const double e = elev[size_t(l)] * kPi / 180;
    t->cos_elev.push_back(std::cos(e));
    t->sin_elev.push_back(std::sin(e));
  }
  const bool vlp = opt.model == VelodyneModel::Vlp16 || opt.model == VelodyneModel::Vlp32c;
  t->cols = opt.image_cols > 0 ? opt.image_cols : vlp ? 1800 : 2048;
  t->opt = std::move(opt);
  return t;
}

}  // namespace

VelodyneDecoder::VelodyneDecoder(VelodyneOptions opt, Sink sink) : tables_(tables_of(std::move(opt))), sink_(std::move(sink)) {}

bool VelodyneDecoder::packet_ok(const uint8_t* d) {
  const VelodyneModel model = tables_->opt.model;
  if (model == VelodyneModel::Hdl64e) return true;
  if (d[1205] != spec_of(model).product) {
    ++stats_.packets_wrong_product;
    stats_.last_product = d[1205];
    return false;
  }
  if (d[1204] != kStrongest && d[1204] != kLast && d[1204] != kDual) return ++stats_.packets_bad_mode, false;
  return true;
}

void VelodyneDecoder::add_packet(const uint8_t* d, size_t size, uint64_t capture_time_ns) {
  ++stats_.packets;
  if (size != kPacketBytes) return void(++stats_.packets_wrong_size);
  if (!packet_ok(d)) return;
  const VelodyneOptions& opt = tables_->opt;
  const Spec s = spec_of(opt.model);
  // Dual-return packets pair blocks: even = last echo, odd = strongest (or second strongest).
  const bool dual = opt.model != VelodyneModel::Hdl64e && d[1204] == kDual;
  Group g[kBlocks];
  int ng = 0;
  for (int b = 0; b < kBlocks; ++b) {
    const uint8_t* blk = d + b * kBlockBytes;
    const uint16_t flag = le16(blk), az = le16(blk + 2);
    const int base = flag == kUpperBlock ? 0 : (opt.model == VelodyneModel::Hdl64e && flag == kLowerBlock) ? 32 : -1;
    if (base < 0 || az >= 36000) {
      ++stats_.blocks_bad;
      continue;
    }
    if (dual && (b % 2 == 1) != (opt.echo == Echo::Strongest)) continue;
    const int firing = dual || opt.model == VelodyneModel::Hdl64e ? b / 2 : b;
    if (ng == 0 || g[ng - 1].firing != firing) g[ng++] = Group{firing, 0, {}, {}, double(az), 0, firing * s.block_us};
    Group& cur = g[ng - 1];
    if (cur.count < 2) cur.block[cur.count] = b * kBlockBytes, cur.laser_base[cur.count++] = base;
  }
  // Azimuth advance per microsecond from the next firing (the last one uses the previous step).
  for (int i = 0; i + 1 < ng; ++i) {
    double step = g[i + 1].az - g[i].az;
    if (step < 0) step += 36000;
    const double us = (g[i + 1].firing - g[i].firing) * s.block_us;
    g[i].rate = step / us > 2.0 ? 0 : step / us;  // > 200 deg/ms is no real rotation
  }
  if (ng > 1) g[ng - 1].rate = g[ng - 2].rate;
  const uint32_t packet_us = le32(d + 1200);
  for (int i = 0; i < ng; ++i)
    for (int seq = 0; seq < s.seqs; ++seq) {
      advance(std::fmod(g[i].az + g[i].rate * seq * s.seq_us, 36000.0), capture_time_ns);
      add_firing(g[i], seq, d, packet_us);
    }
}

// Tracks coverage and starts a new frame where the azimuth wraps.
void VelodyneDecoder::advance(double az, uint64_t capture_time_ns) {
  if (active_ && turn_.wraps(az)) end_frame();
  if (!active_) {
    active_ = true;
    frame_ = VelodyneRevolution{};
    // About as much as the last frame: no regrowing as it comes.
    frame_.firings.reserve(last_firings_ + last_firings_ / 16);
    frame_.packets.reserve(last_bytes_ + last_bytes_ / 16);
    frame_.index = next_index_++;
    frame_.capture_time_ns = capture_time_ns;
    frame_.tables = tables_;
    copied_ = 0;
    turn_.start(az);
  }
  turn_.add(az);
}

void VelodyneDecoder::add_firing(const Group& g, int seq, const uint8_t* packet, uint32_t packet_us) {
  if (copied_ != stats_.packets) {  // its packet's first firing in this frame
    frame_.packets.insert(frame_.packets.end(), packet, packet + kPacketBytes);
    copied_ = stats_.packets;
  }
  const size_t at = frame_.packets.size() - kPacketBytes;
  VelodyneFiring f;
  for (int k = 0; k < g.count; ++k) f.block[k] = at + size_t(g.block[k]), f.laser_base[k] = g.laser_base[k];
  f.count = g.count, f.seq = seq, f.packet_us = packet_us;
  f.az = g.az, f.rate = g.rate, f.t_us = g.t_us;
  frame_.firings.push_back(f);
}

void VelodyneDecoder::end_frame() {
  active_ = false;
  const size_t firings = frame_.firings.size();
  last_firings_ = firings, last_bytes_ = frame_.packets.size();  // frame_ may be moved to the sink below
  if (!turn_.complete(firings)) return void(++stats_.frames_incomplete);
  ++stats_.frames_complete;
  if (sink_) sink_(std::move(frame_));
}

void VelodyneDecoder::finish() {
  if (active_) end_frame();
}

namespace {

// sin and cos of every azimuth of a firing sequence, in one pass the compiler
// vectorizes (per point, the one costly step of decoding).
TULIP_CLONES
void sincos_deg(const double* deg, int n, float* s, float* c) {
  for (int i = 0; i < n; ++i) fast_sincos_deg(deg[i], s[i], c[i]);
}

// The points of a revolution's firings, in order.
class FrameMaker {
 public:
  explicit FrameMaker(const VelodyneRevolution& rev) : rev_(rev), t_(*rev.tables), spec_(spec_of(t_.opt.model)) {
    frame_.index = rev.index;
    frame_.capture_time_ns = rev.capture_time_ns;
    const size_t slots = rev.firings.size() * size_t(spec_.lasers);  // at most a point per laser
    frame_.cloud.points.reserve(slots);
    frame_.cloud.ring.reserve(slots);
    frame_.cloud.time.reserve(slots);
    if (t_.opt.image) frame_.image = RangeImage(spec_.lasers, t_.cols);
  }
  VelodyneFrame take() {
    for (const VelodyneFiring& f : rev_.firings) add(f);
    return std::move(frame_);
  }

 private:
  bool vlp16() const { return t_.opt.model == VelodyneModel::Vlp16; }
  int laser_of(const VelodyneFiring& f, int k, int ch) const { return f.laser_base[k] + (vlp16() ? ch % 16 : ch); }
  double t_in_of(const VelodyneFiring& f, int ch) const {
    return f.seq * spec_.seq_us + channel_offset_us(t_.opt.model, ch);
  }
  double azimuth_deg(const VelodyneFiring& f, int laser, double t_in) const {
    return mod360((f.az + f.rate * t_in) / 100.0 - t_.opt.calibration.azimuth_offset_deg[size_t(laser)]);
  }
  void add(const VelodyneFiring& f);

  const VelodyneRevolution& rev_;
  const VelodyneTables& t_;
  const Spec spec_;
  VelodyneFrame frame_;
  bool have_time_ = false;
  double start_us_ = 0;
};

void FrameMaker::add(const VelodyneFiring& f) {
  const VelodyneCalibration& cal = t_.opt.calibration;
  const int ch0 = vlp16() ? f.seq * 16 : 0, ch1 = vlp16() ? ch0 + 16 : kChannels;
  constexpr int kMax = 2 * kChannels;
  double az[kMax] = {}, dist[kMax], t_us[kMax];  // az zeroed: GCC cannot see n > 0
  int laser[kMax];
  float sn[kMax], cs[kMax];
  uint8_t keep[kMax];
  const uint8_t* at[kMax];
  int n = 0;
  for (int k = 0; k < f.count; ++k)
    for (int ch = ch0; ch < ch1; ++ch, ++n) {
      const int l = laser[n] = laser_of(f, k, ch);
      const double t_in = t_in_of(f, ch);
      at[n] = rev_.packets.data() + f.block[k] + 4 + 3 * ch;
      const uint16_t raw = le16(at[n]);
      az[n] = azimuth_deg(f, l, t_in);
      dist[n] = raw * cal.distance_unit_m + cal.distance_offset_m[size_t(l)];
      keep[n] = raw != 0 && dist[n] > 0;
      t_us[n] = double(f.packet_us) + f.t_us + t_in;
    }
  sincos_deg(az, n, sn, cs);
  if (!have_time_)
    for (int i = 0; i < n && !have_time_; ++i)
      if (keep[i]) start_us_ = t_us[i], have_time_ = true;
  // The firing's returns written unconditionally and kept by advancing m:
  // no branch per point, one append per firing.
  Point pts[kMax];
  int rings[kMax];
  float times[kMax];
  int m = 0;
  for (int i = 0; i < n; ++i) {
    const size_t l = size_t(laser[i]);
    const double ce = t_.cos_elev[l], se = t_.sin_elev[l];
    double rel = t_us[i] - start_us_;
    if (rel < -kHourUs / 2) rel += kHourUs;  // the timestamp counts microseconds past the hour
    pts[m] = {float(dist[i] * ce * cs[i]), float(-dist[i] * ce * sn[i]), float(dist[i] * se), float(at[i][2])};
    rings[m] = t_.ring_of[l];
    times[m] = float(rel * 1e-6);
    if (t_.opt.image && keep[i]) place_in_image(frame_.image, rings[m], az[i], float(dist[i]), pts[m].intensity);
    m += keep[i];
  }
  PointCloud& c = frame_.cloud;
  c.points.insert(c.points.end(), pts, pts + m);
  c.ring.insert(c.ring.end(), rings, rings + m);
  c.time.insert(c.time.end(), times, times + m);
}

}  // namespace

VelodyneFrame make_velodyne_frame(const VelodyneRevolution& rev) { return FrameMaker(rev).take(); }

}  // namespace tulip
