// Ouster lidar packets -> frames.
#include "lidar/formats/ouster.h"

#include <algorithm>
#include <cmath>

namespace tulip {

namespace {

uint16_t le16(const uint8_t* p) { return uint16_t(p[0] | p[1] << 8); }
uint32_t le32(const uint8_t* p) { return uint32_t(le16(p)) | uint32_t(le16(p + 2)) << 16; }
uint64_t le64(const uint8_t* p) { return uint64_t(le32(p)) | uint64_t(le32(p + 4)) << 32; }

constexpr double kPi = 3.14159265358979323846;
constexpr size_t kPacketHeader = 32, kPacketFooter = 32;  // non-LEGACY profiles
constexpr uint16_t kLidarPacketType = 1;

size_t pixel_bytes(OusterProfile p) {
  switch (p) {
    case OusterProfile::Legacy: return 12;
    case OusterProfile::Single: return 12;
    case OusterProfile::Dual: return 16;
    case OusterProfile::LowData: return 4;
  }
  return 0;
}

// Range (mm) and reflectivity of one pixel; the dual profile's first return.
void decode_pixel(OusterProfile p, const uint8_t* px, uint32_t& range_mm, uint16_t& refl) {
  switch (p) {
    case OusterProfile::Legacy:
      range_mm = le32(px) & 0xfffff, refl = le16(px + 4);
      return;
    case OusterProfile::Single:
      range_mm = le32(px) & 0x7ffff, refl = px[4];
      return;
    case OusterProfile::Dual:
      range_mm = le32(px) & 0x7ffff, refl = px[3];
      return;
    case OusterProfile::LowData:
      range_mm = uint32_t(le16(px) & 0x7fff) * 8, refl = px[2];  // 8 mm units
      return;
  }
}

bool in_window(const OusterMetadata& m, int c) {
  return m.column_first <= m.column_last ? (c >= m.column_first && c <= m.column_last)
                                         : (c >= m.column_first || c <= m.column_last);
}

}  // namespace

int ouster_destaggered_column(int c, int shift, int width) { return ((c + shift) % width + width) % width; }

namespace {

std::shared_ptr<const OusterTables> tables_of(const OusterMetadata& meta) {
  auto t = std::make_shared<OusterTables>();
  t->meta = meta;
  const int H = meta.pixels_per_column, W = meta.columns_per_frame;
  // point_mm = (r - n) * beam_dir + beam_origin, then lidar_to_sensor; kept
  // as r * dir + offset with the transform folded in.
  const double* T = meta.lidar_to_sensor.data();
  const double nx = meta.beam_origin_mm, nz = meta.beam_origin_z_mm, n = std::hypot(nx, nz);
  t->dir.resize(size_t(H) * W * 3);
  t->offset.resize(size_t(H) * W * 3);
  for (int r = 0; r < H; ++r) {
    const double phi = meta.altitude_deg[r] * kPi / 180, theta_a = -meta.azimuth_deg[r] * kPi / 180;
    for (int c = 0; c < W; ++c) {
      const double theta_e = 2 * kPi * (1 - double(c) / W);
      const double d[3] = {std::cos(theta_e + theta_a) * std::cos(phi), std::sin(theta_e + theta_a) * std::cos(phi),
                           std::sin(phi)};
      const double o[3] = {nx * std::cos(theta_e) - n * d[0], nx * std::sin(theta_e) - n * d[1], nz - n * d[2]};
      double* dd = &t->dir[(size_t(r) * W + c) * 3];
      double* oo = &t->offset[(size_t(r) * W + c) * 3];
      for (int i = 0; i < 3; ++i) {
        dd[i] = T[4 * i] * d[0] + T[4 * i + 1] * d[1] + T[4 * i + 2] * d[2];
        oo[i] = T[4 * i] * o[0] + T[4 * i + 1] * o[1] + T[4 * i + 2] * o[2] + T[4 * i + 3];
      }
    }
  }
  return t;
}

}  // namespace

OusterDecoder::OusterDecoder(const OusterMetadata& meta, Sink sink)
    : tables_(tables_of(meta)), meta_(tables_->meta), sink_(std::move(sink)) {
  const bool legacy = meta_.profile == OusterProfile::Legacy;
  pixel_bytes_ = pixel_bytes(meta_.profile);
  header_bytes_ = legacy ? 0 : kPacketHeader;
  column_bytes_ = (legacy ? 16 + 4 : 12) + size_t(meta_.pixels_per_column) * pixel_bytes_;
  packet_bytes_ = ouster_packet_bytes(meta_);
}

void OusterDecoder::add_packet(const uint8_t* data, size_t size) {
  ++stats_.packets;
  if (size != packet_bytes_) {
    ++stats_.packets_wrong_size;
    stats_.last_wrong_size = size;
    return;
  }
  uint16_t frame_id = 0;
  if (meta_.profile != OusterProfile::Legacy) {
    if (le16(data) != kLidarPacketType) {
      ++stats_.packets_wrong_type;
      return;
    }
    frame_id = le16(data + 2);
  }
  for (int i = 0; i < meta_.columns_per_packet; ++i) add_column(data + header_bytes_ + size_t(i) * column_bytes_, frame_id);
}

void OusterDecoder::add_column(const uint8_t* col, uint16_t packet_frame_id) {
  const bool legacy = meta_.profile == OusterProfile::Legacy;
  const uint16_t frame_id = legacy ? le16(col + 10) : packet_frame_id;  // LEGACY: per column
  if (!active_ || frame_id != frame_.frame_id) {
    if (active_) end_frame();
    start_frame(frame_id);
  }
  const int W = meta_.columns_per_frame, H = meta_.pixels_per_column;
  const int mid = le16(col + 8);
  const bool valid = legacy ? le32(col + column_bytes_ - 4) == 0xffffffffu : (le16(col + 10) & 1) != 0;
  if (mid < W && !in_window(meta_, mid)) return;  // outside the window: the sensor sends blanks
  if (mid >= W || !valid) {
    ++stats_.columns_invalid;
    return;
  }
  const uint8_t* px = col + (legacy ? 16 : 12);
  for (int r = 0; r < H; ++r, px += pixel_bytes_)
    decode_pixel(meta_.profile, px, frame_.range_mm[size_t(r) * W + mid], frame_.reflectivity[size_t(r) * W + mid]);
  frame_.column_time[mid] = le64(col);
  frame_.column_ok[mid] = 1;
}

// Fresh buffers: the last frame's went to the sink with it.
void OusterDecoder::start_frame(uint16_t frame_id) {
  const size_t H = size_t(meta_.pixels_per_column), W = size_t(meta_.columns_per_frame);
  frame_.range_mm.assign(H * W, 0u);
  frame_.reflectivity.assign(H * W, uint16_t(0));
  frame_.column_time.assign(W, 0ull);
  frame_.column_ok.assign(W, uint8_t(0));
  frame_.frame_id = frame_id;
  frame_.tables = tables_;
  active_ = true;
}

bool OusterDecoder::window_complete() const {
  for (int c = 0; c < meta_.columns_per_frame; ++c)
    if (in_window(meta_, c) && !frame_.column_ok[size_t(c)]) return false;
  return true;
}

void OusterDecoder::end_frame() {
  active_ = false;
  if (!window_complete()) {
    ++stats_.frames_incomplete;
    return;
  }
  ++stats_.frames_complete;
  if (sink_) sink_(std::move(frame_));
}

void OusterDecoder::finish() {
  if (active_) end_frame();
}

OusterFrame make_ouster_frame(const OusterScan& scan) {
  const OusterTables& t = *scan.tables;
  const OusterMetadata& meta = t.meta;
  const int H = meta.pixels_per_column, W = meta.columns_per_frame;
  OusterFrame f;
  f.frame_id = scan.frame_id;
  f.timestamp_ns = UINT64_MAX;
  for (int c = 0; c < W; ++c)
    if (scan.column_ok[size_t(c)]) f.timestamp_ns = std::min(f.timestamp_ns, scan.column_time[size_t(c)]);
  f.image = RangeImage(H, W);
  PointCloud& cloud = f.cloud;
  for (int r = 0; r < H; ++r) {
    const int shift = meta.pixel_shift_by_row[r];
    for (int j = 0; j < W; ++j) {
      const int c = ouster_destaggered_column(j, -shift, W);  // the measurement id landing in column j
      const size_t k = size_t(r) * W + c;
      const uint32_t mm = scan.range_mm[k];
      f.image.range[size_t(r) * W + j] = float(mm / 1000.0);
      f.image.intensity[size_t(r) * W + j] = float(scan.reflectivity[k]);
      if (mm == 0) continue;
      const double* d = &t.dir[k * 3];
      const double* o = &t.offset[k * 3];
      cloud.points.push_back({float((mm * d[0] + o[0]) / 1000), float((mm * d[1] + o[1]) / 1000),
                              float((mm * d[2] + o[2]) / 1000), float(scan.reflectivity[k])});
      cloud.ring.push_back(r);
      cloud.time.push_back(float(double(scan.column_time[size_t(c)] - f.timestamp_ns) * 1e-9));
    }
  }
  return f;
}

}  // namespace tulip
