// Hesai Pandar64 point cloud packets -> revolutions.
#include "lidar/formats/hesai.h"

#include <cmath>
#include <sstream>

#include "lidar/fast_angles.h"
#include "lidar/sensor_tables.h"
#include "util/atomic_file.h"
#include "util/error.h"

namespace tulip {

namespace {

uint16_t le16(const uint8_t* p) { return uint16_t(p[0] | p[1] << 8); }
uint32_t le32(const uint8_t* p) { return uint32_t(le16(p)) | uint32_t(le16(p + 2)) << 16; }

constexpr double kPi = 3.14159265358979323846;
// Header (8 bytes), 6 blocks of an azimuth and 64 channels of 3 bytes, tail.
constexpr int kChannels = 64, kBlocks = 6, kHeaderBytes = 8, kBlockBytes = 2 + 3 * kChannels;
constexpr int kTail = kHeaderBytes + kBlocks * kBlockBytes;  // 1172
constexpr int kTimestampAt = kTail + 10, kModeAt = kTail + 14;
constexpr uint8_t kStrongest = 0x37, kLast = 0x38, kDual = 0x39;
constexpr double kFiringUs = 55.56;  // one round of firing (a block, or a dual pair)
constexpr double kSecondUs = 1e6;    // the timestamp counts microseconds within the UTC second

// The channels' Pandar64 horizontal angle offsets, channel 1 first (the
// manual's angle-correction table; elevations are the pandar64 profile's).
const double kPandar64AzimuthOffset[kChannels] = {
    -1.042, -1.042, -1.042, -1.042, -1.042, -1.042, 1.042,  3.125,  5.208,  -5.208, -3.125, -1.042, 1.042,
    3.125,  5.208,  -5.208, -3.125, -1.042, 1.042,  3.125,  5.208,  -5.208, -3.125, -1.042, 1.042,  3.125,
    5.208,  -5.208, -3.125, -1.042, 1.042,  3.125,  5.208,  -5.208, -3.125, -1.042, 1.042,  3.125,  5.208,
    -5.208, -3.125, -1.042, 1.042,  3.125,  5.208,  -5.208, -3.125, -1.042, 1.042,  3.125,  5.208,  -5.208,
    -3.125, -1.042, -1.042, -1.042, -1.042, -1.042, -1.042, -1.042, -1.042, -1.042, -1.042, -1.042};

void check_calibration(const HesaiCalibration& c, const std::string& path) {
  if (c.elevation_deg.size() != size_t(kChannels) || c.azimuth_offset_deg.size() != size_t(kChannels))
    throw file_error(path, "an angle correction needs 64 channels, got " + std::to_string(c.elevation_deg.size()));
  for (size_t i = 0; i < c.elevation_deg.size(); ++i) {
    if (!(std::abs(c.elevation_deg[i]) <= 90))
      throw file_error(path, "channel " + std::to_string(i + 1) + ": elevation outside [-90, 90] deg");
    if (!(std::abs(c.azimuth_offset_deg[i]) <= 180))
      throw file_error(path, "channel " + std::to_string(i + 1) + ": azimuth offset outside [-180, 180] deg");
  }
}

// `line` as "channel,elevation,azimuth"; false when it is not three numbers.
bool parse_correction(const std::string& line, int& channel, double& elev, double& az) {
  std::istringstream in(line);
  char c1 = 0, c2 = 0;
  if (!(in >> channel >> c1 >> elev >> c2 >> az) || c1 != ',' || c2 != ',') return false;
  in >> std::ws;
  return in.eof();
}

std::shared_ptr<const HesaiTables> tables_of(HesaiOptions opt) {
  auto t = std::make_shared<HesaiTables>();
  if (opt.calibration.elevation_deg.empty()) opt.calibration = hesai_default_calibration();
  check_calibration(opt.calibration, "Hesai angle correction");
  t->ring_of = rings_by_elevation(opt.calibration.elevation_deg);
  for (double e : opt.calibration.elevation_deg) {
    t->cos_elev.push_back(std::cos(e * kPi / 180));
    t->sin_elev.push_back(std::sin(e * kPi / 180));
  }
  t->cols = opt.image_cols > 0 ? opt.image_cols : 1800;
  t->opt = std::move(opt);
  return t;
}

}  // namespace

bool is_hesai_model(const std::string& name) { return name == "pandar64"; }

HesaiCalibration hesai_default_calibration() {
  SensorProfile p;
  sensor_table_profile("pandar64", 0, p);  // elevations top beam first, as channels count
  HesaiCalibration c;
  c.elevation_deg.assign(p.elevation_deg.begin(), p.elevation_deg.end());
  c.azimuth_offset_deg.assign(kPandar64AzimuthOffset, kPandar64AzimuthOffset + kChannels);
  return c;
}

HesaiCalibration read_hesai_calibration(const std::string& path) {
  std::istringstream in(read_file(path));
  HesaiCalibration c;
  c.elevation_deg.assign(kChannels, 0), c.azimuth_offset_deg.assign(kChannels, 0);
  std::vector<bool> seen(kChannels, false);
  std::string line;
  int n = 0, line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.find_first_not_of(" \t") == std::string::npos) continue;
    int ch;
    double e, a;
    if (!parse_correction(line, ch, e, a)) {
      if (line_no == 1) continue;  // the header
      throw file_error(path, "line " + std::to_string(line_no) + " is not `channel,elevation,azimuth`");
    }
    if (ch < 1 || ch > kChannels || seen[size_t(ch - 1)])
      throw file_error(path, "line " + std::to_string(line_no) + ": channel " + std::to_string(ch) +
                                 (ch < 1 || ch > kChannels ? " is not 1-64" : " appears twice"));
    seen[size_t(ch - 1)] = true, ++n;
    c.elevation_deg[size_t(ch - 1)] = e, c.azimuth_offset_deg[size_t(ch - 1)] = a;
  }
  if (n != kChannels) throw file_error(path, "an angle correction needs 64 channels, got " + std::to_string(n));
  check_calibration(c, path);
  return c;
}

HesaiDecoder::HesaiDecoder(HesaiOptions opt, Sink sink) : tables_(tables_of(std::move(opt))), sink_(std::move(sink)) {}

bool HesaiDecoder::packet_ok(const uint8_t* d, size_t size) {
  if (size != kPacketBytes && size != kPacketBytesWithSequence) {
    stats_.last_wrong_size = size;
    return ++stats_.packets_wrong_size, false;
  }
  if (d[0] != 0xee || d[1] != 0xff || d[2] != kChannels || d[3] != kBlocks || d[5] == 0)
    return ++stats_.packets_bad_header, false;
  const uint8_t mode = d[kModeAt];
  if (mode != kStrongest && mode != kLast && mode != kDual) return ++stats_.packets_bad_mode, false;
  return true;
}

void HesaiDecoder::add_packet(const uint8_t* d, size_t size, uint64_t capture_time_ns) {
  ++stats_.packets;
  if (!packet_ok(d, size)) return;
  const bool dual = d[kModeAt] == kDual;
  const double unit_m = d[5] * 1e-3, packet_us = le32(d + kTimestampAt);
  bool copied = false;
  for (int b = 0; b < kBlocks; ++b) {
    // Dual return: the odd-numbered block of a pair (the manual counts from 1) holds the last return.
    if (dual && (b % 2 == 0) != (tables_->opt.echo == Echo::Last)) continue;
    const uint8_t* blk = d + kHeaderBytes + b * kBlockBytes;
    const double az = le16(blk);
    if (az >= 36000) {
      ++stats_.blocks_bad;
      continue;
    }
    const bool starts = advance(az, capture_time_ns);
    if (starts || !copied) {  // the packet's first block in this frame
      frame_.packets.insert(frame_.packets.end(), d, d + size);
      copied = true;
    }
    // The packet's time is the last round's firing.
    const int rounds_after = dual ? (kBlocks - 1 - b) / 2 : kBlocks - 1 - b;
    const size_t at = frame_.packets.size() - size + size_t(kHeaderBytes + b * kBlockBytes);
    frame_.blocks.push_back({at, az, packet_us - rounds_after * kFiringUs, unit_m});
  }
}

// Tracks coverage and starts a new frame where the azimuth wraps; true
// when this block starts one.
bool HesaiDecoder::advance(double az, uint64_t capture_time_ns) {
  if (active_ && turn_.wraps(az)) end_frame();
  const bool starts = !active_;
  if (starts) {
    active_ = true;
    frame_ = HesaiRevolution{};
    frame_.index = next_index_++;
    frame_.capture_time_ns = capture_time_ns;
    frame_.tables = tables_;
    turn_.start(az);
  }
  turn_.add(az);
  return starts;
}

void HesaiDecoder::end_frame() {
  active_ = false;
  if (!turn_.complete(frame_.blocks.size())) return void(++stats_.frames_incomplete);
  ++stats_.frames_complete;
  if (sink_) sink_(std::move(frame_));
}

void HesaiDecoder::finish() {
  if (active_) end_frame();
}

HesaiFrame make_hesai_frame(const HesaiRevolution& rev) {
  const HesaiTables& t = *rev.tables;
  const HesaiCalibration& cal = t.opt.calibration;
  HesaiFrame f;
  f.index = rev.index, f.capture_time_ns = rev.capture_time_ns;
  if (t.opt.image) f.image = RangeImage(kChannels, t.cols);
  PointCloud& c = f.cloud;
  const double start_us = rev.blocks.empty() ? 0 : rev.blocks.front().t_us;
  for (const HesaiBlock& b : rev.blocks) {
    double rel = b.t_us - start_us;
    if (rel < -kSecondUs / 2) rel += kSecondUs;
    for (int ch = 0; ch < kChannels; ++ch) {
      const uint8_t* unit = rev.packets.data() + b.at + 2 + 3 * ch;
      const uint16_t raw = le16(unit);
      if (raw == 0) continue;
      const double d = raw * b.distance_unit_m, az = mod360(b.azimuth_cdeg / 100 + cal.azimuth_offset_deg[size_t(ch)]);
      const double a = az * kPi / 180, ce = t.cos_elev[size_t(ch)], se = t.sin_elev[size_t(ch)];
      c.points.push_back({float(d * ce * std::cos(a)), float(-d * ce * std::sin(a)), float(d * se), float(unit[2])});
      c.ring.push_back(t.ring_of[size_t(ch)]);
      c.time.push_back(float(rel * 1e-6));
      if (t.opt.image) place_in_image(f.image, c.ring.back(), az, float(d), float(unit[2]));
    }
  }
  return f;
}

}  // namespace tulip
