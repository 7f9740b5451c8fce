// Synthetic sensor captures for the capture tests: a pcap builder (Ethernet /
// Linux cooked, IPv4 with fragmentation, UDP; lidar/formats/pcap.h's pieces)
// and packet encoders written from Ouster's and Velodyne's published layouts.
#pragma once
#include <algorithm>
#include <array>
#include <cstdio>
#include <cmath>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "lidar/formats/hesai.h"
#include "lidar/formats/ouster.h"
#include "lidar/formats/pcap.h"
#include "lidar/formats/velodyne.h"
#include "util/bytes.h"

namespace tulip::testing {

using tulip::put_be;
using tulip::put_le;
inline std::string le(uint64_t v, int bytes) {
  std::string s(size_t(bytes), '\0');
  put_le(s, 0, v, bytes);
  return s;
}

// ---------------------------------------------------------------- pcap

// A capture being written: records of frames, or of UDP datagrams split
// into IPv4 fragments beyond the MTU.
struct PcapBuilder {
  uint32_t link;
  std::string bytes;
  uint16_t next_id = 100;
  size_t mtu = 1500;
  bool vlan = false;  // Ethernet: add an 802.1Q tag

  explicit PcapBuilder(uint32_t link_type = kLinkEthernet, uint32_t snaplen = 65535)
      : link(link_type), bytes(pcap_file_header(link_type, snaplen)) {}
  void record(const std::string& frame, uint64_t t_ns, size_t caplen = SIZE_MAX) {
    bytes += pcap_record(frame, t_ns, caplen);
  }
  std::string link_header() const { return link == kLinkLinuxSll ? linux_sll_header() : ethernet_header(vlan); }
  // One datagram, split into IPv4 fragments beyond the MTU (in order unless `reverse_fragments`).
  void datagram(const std::string& payload, uint16_t dport, uint64_t t_ns, bool reverse_fragments = false) {
    const std::string u = udp_datagram(payload, dport);
    const uint16_t id = next_id++;
    if (u.size() + 20 <= mtu) return record(link_header() + ipv4_packet(u, id, false, 0), t_ns);
    const size_t chunk = (mtu - 20) / 8 * 8;
    std::vector<std::string> frags;
    for (size_t off = 0; off < u.size(); off += chunk)
      frags.push_back(link_header() + ipv4_packet(u.substr(off, chunk), id, off + chunk < u.size(), off));
    if (reverse_fragments) std::reverse(frags.begin(), frags.end());
    for (const auto& f : frags) record(f, t_ns);
  }
};

// ---------------------------------------------------------------- Ouster

enum class MetaLayout { OldFlat, Flat, Nested };

struct OusterSpec {
  OusterProfile profile = OusterProfile::LowData;
  int H = 8, W = 512, cpp = 16;
  int first = 0, last = 511;
  std::vector<int> shift;
  std::vector<double> alt, az;
  double origin_mm = 15.806, origin_z_mm = 0;
  std::array<double, 16> T = {-1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1, 36.18, 0, 0, 0, 1};
  int port = 7502;

  explicit OusterSpec(OusterProfile p = OusterProfile::LowData, int h = 8) : profile(p), H(h) {
    for (int r = 0; r < H; ++r) {
      shift.push_back((3 - r % 4) * 3);  // 512 columns: Ouster's 9 6 3 0 pattern
      alt.push_back(20.5 - r * 41.0 / (H - 1));
      az.push_back(r % 4 == 0 ? 4.2 : r % 4 == 1 ? 1.4 : r % 4 == 2 ? -1.4 : -4.2);
    }
  }
};

inline std::string json_number(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.17g", v);
  return b;
}
inline std::string json_array(const std::vector<double>& v) {
  std::string s = "[";
  for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + json_number(v[i]);
  return s + "]";
}
template <class T>
std::vector<double> doubles(const T& v) {
  return std::vector<double>(v.begin(), v.end());
}

inline std::string ouster_meta_json(const OusterSpec& s, MetaLayout layout) {
  const std::string mode = "\"lidar_mode\": \"" + std::to_string(s.W) + "x10\"";
  const std::string beams = "\"beam_altitude_angles\": " + json_array(s.alt) +
                            ", \"beam_azimuth_angles\": " + json_array(s.az);
  const std::string origin_v = "\"lidar_origin_to_beam_origin_mm\": " + json_number(s.origin_mm);
  const std::string l2s = "\"lidar_to_sensor_transform\": " + json_array(doubles(s.T));
  const std::string fmt = "\"pixels_per_column\": " + std::to_string(s.H) +
                          ", \"columns_per_packet\": " + std::to_string(s.cpp) +
                          ", \"columns_per_frame\": " + std::to_string(s.W) +
                          ", \"pixel_shift_by_row\": " + json_array(doubles(s.shift)) + ", \"column_window\": [" +
                          std::to_string(s.first) + ", " + std::to_string(s.last) + "], \"udp_profile_lidar\": \"" +
                          ouster_profile_name(s.profile) + "\"";
  const std::string port = "\"udp_port_lidar\": " + std::to_string(s.port);
  if (layout == MetaLayout::OldFlat) return "{" + beams + ", " + mode + "}";
  if (layout == MetaLayout::Flat)
    return "{" + beams + ", " + origin_v + ", " + l2s + ", " + mode + ", " + port + ", \"data_format\": {" + fmt + "}}";
  const std::array<double, 16> b2l = {1, 0, 0, s.origin_mm, 0, 1, 0, 0, 0, 0, 1, s.origin_z_mm, 0, 0, 0, 1};
  return "{\"sensor_info\": {\"prod_line\": \"OS-1-" + std::to_string(s.H) + "\"}, \"beam_intrinsics\": {" + beams +
         ", " + origin_v + ", \"beam_to_lidar_transform\": " + json_array(doubles(b2l)) +
         "}, \"lidar_intrinsics\": {" + l2s + "}, \"config_params\": {" + mode + ", " + port +
         ", \"udp_profile_lidar\": \"" + ouster_profile_name(s.profile) + "\"}, \"lidar_data_format\": {" + fmt + "}}";
}

// What one pixel carries; the encoders pack it the way each profile does.
struct OusterPixel {
  uint32_t range_mm = 0, range2_mm = 0;
  uint16_t refl = 0, refl2 = 0;
};
using PixelFn = std::function<OusterPixel(int row, int mid)>;

inline size_t ouster_pixel_bytes(OusterProfile p) {
  return p == OusterProfile::LowData ? 4 : p == OusterProfile::Dual ? 16 : 12;
}

// Flag bits above the range are set on purpose: decoders must mask them off.
inline void encode_pixel(std::string& s, size_t at, OusterProfile p, const OusterPixel& px) {
  switch (p) {
    case OusterProfile::Legacy:
      put_le(s, at, px.range_mm | 0xabc00000u, 4), put_le(s, at + 4, px.refl, 2), put_le(s, at + 6, 0x1234, 2),
          put_le(s, at + 8, 0x0567, 2);
      break;
    case OusterProfile::Single:
      put_le(s, at, px.range_mm | (0x1fu << 19), 4), s[at + 4] = char(px.refl), put_le(s, at + 6, 777, 2),
          put_le(s, at + 8, 55, 2);
      break;
    case OusterProfile::Dual:
      put_le(s, at, px.range_mm | (0x1fu << 19), 3), s[at + 3] = char(px.refl);
      put_le(s, at + 4, px.range2_mm | (0x1fu << 19), 3), s[at + 7] = char(px.refl2);
      put_le(s, at + 8, 900, 2), put_le(s, at + 10, 800, 2), put_le(s, at + 12, 70, 2);
      break;
    case OusterProfile::LowData:
      put_le(s, at, (px.range_mm / 8) | 0x8000u, 2), s[at + 2] = char(px.refl), s[at + 3] = char(0x99);
      break;
  }
}

inline uint64_t ouster_column_time(int frame, int mid, int W) { return 5000000000ull + uint64_t(frame) * 100000000ull + uint64_t(mid) * 100000000ull / W; }

// The packet of columns [c0, c0 + cpp) of frame `frame`; `valid(mid)` sets the status.
inline std::string ouster_packet(const OusterSpec& s, int frame, int c0, const PixelFn& px,
                                 const std::function<bool(int)>& valid = nullptr) {
  const bool legacy = s.profile == OusterProfile::Legacy;
  const size_t pb = ouster_pixel_bytes(s.profile), ch = legacy ? 16 : 12;
  const size_t col_bytes = ch + size_t(s.H) * pb + (legacy ? 4 : 0), head = legacy ? 0 : 32;
  std::string p(head + size_t(s.cpp) * col_bytes + (legacy ? 0 : 32), '\0');
  if (!legacy) put_le(p, 0, 1, 2), put_le(p, 2, uint16_t(frame), 2), put_le(p, 4, 0x123456, 3), put_le(p, 7, 992233445566ull, 5);
  for (int i = 0; i < s.cpp; ++i) {
    const int mid = c0 + i;
    const size_t at = head + size_t(i) * col_bytes;
    const bool ok = !valid || valid(mid);
    put_le(p, at, ouster_column_time(frame, mid, s.W), 8);
    put_le(p, at + 8, uint16_t(mid), 2);
    if (legacy) put_le(p, at + 10, uint16_t(frame), 2), put_le(p, at + 12, uint32_t(mid * 90112 / s.W), 4);
    else put_le(p, at + 10, ok ? 0x0001 : 0x0000, 2);
    if (legacy) put_le(p, at + col_bytes - 4, ok ? 0xffffffffu : 0u, 4);
    for (int r = 0; r < s.H; ++r) encode_pixel(p, at + ch + size_t(r) * pb, s.profile, px(r, mid));
  }
  return p;
}

// A deterministic scene per frame, within the profile's range field.
inline OusterPixel ouster_scene(OusterProfile p, int frame, int r, int c) {
  OusterPixel px;
  if ((r * 3 + c + frame) % 11 == 0) return px;  // no return
  const uint32_t limit = p == OusterProfile::LowData ? 0x7fff * 8 : p == OusterProfile::Legacy ? 0xfffff : 0x7ffff;
  uint32_t mm = 300 + uint32_t((r * 7919 + c * 104729 + frame * 31337) % 200000);
  if (p == OusterProfile::LowData) mm = mm / 8 * 8;
  px.range_mm = std::min(mm, limit / 8 * 8);
  px.range2_mm = (px.range_mm + 12345) % 0x7ffff;
  px.refl = uint16_t((r * 13 + c * 7 + frame) % 256);
  px.refl2 = uint16_t(255 - px.refl);
  return px;
}

// Ouster's documented range -> xyz (sensor frame, metres) for pixel (row, mid).
inline std::array<double, 3> ouster_xyz(const OusterSpec& s, int row, int mid, double range_mm) {
  const double pi = 3.14159265358979323846;
  const double te = 2 * pi * (1 - double(mid) / s.W), ta = -2 * pi * s.az[row] / 360, phi = 2 * pi * s.alt[row] / 360;
  const double n = std::hypot(s.origin_mm, s.origin_z_mm);
  const double x = (range_mm - n) * std::cos(te + ta) * std::cos(phi) + s.origin_mm * std::cos(te);
  const double y = (range_mm - n) * std::sin(te + ta) * std::cos(phi) + s.origin_mm * std::sin(te);
  const double z = (range_mm - n) * std::sin(phi) + s.origin_z_mm;
  std::array<double, 3> out{};
  for (int i = 0; i < 3; ++i) out[i] = (s.T[4 * i] * x + s.T[4 * i + 1] * y + s.T[4 * i + 2] * z + s.T[4 * i + 3]) / 1000;
  return out;
}

// ---------------------------------------------------------------- Velodyne

struct VeloSpec {
  VelodyneModel model = VelodyneModel::Vlp16;
  uint8_t mode = 0x37;      // 0x37 strongest, 0x38 last, 0x39 dual
  int step = 40;            // centidegrees between firings (blocks / block pairs)
  int start = 20000;        // azimuth of the first firing
  int packets = 10;
  uint32_t t0_us = 3599900000u;  // 0.1 s before the hour: the timestamp wraps inside the capture
};

inline double velo_block_us(VelodyneModel m) {
  return m == VelodyneModel::Vlp16 ? 110.592 : m == VelodyneModel::Vlp32c ? 55.296 : m == VelodyneModel::Hdl32e ? 46.08 : 48.0;
}
inline int velo_firings_per_packet(const VeloSpec& s) {
  return s.mode == 0x39 || s.model == VelodyneModel::Hdl64e ? 6 : 12;
}
inline uint32_t velo_packet_time(const VeloSpec& s, int p) {
  return uint32_t(std::fmod(s.t0_us + std::floor(p * velo_firings_per_packet(s) * velo_block_us(s.model)), 3600e6));
}
inline int velo_azimuth(const VeloSpec& s, int firing) { return (s.start + firing * s.step) % 36000; }
// Raw distance of (firing, block of the pair, channel); 0 = no return.
inline uint16_t velo_raw(int firing, int which, int ch) {
  if ((firing + ch) % 13 == 0) return 0;
  return uint16_t(400 + (firing * 37 + ch * 101) % 20000 + which * 333);
}
inline uint8_t velo_refl(int firing, int ch) { return uint8_t((firing + ch * 3) % 256); }

inline std::string velodyne_packet(const VeloSpec& s, int p) {
  std::string d(1206, '\0');
  const int fpp = velo_firings_per_packet(s);
  for (int b = 0; b < 12; ++b) {
    const bool pair = fpp == 6;
    const int firing = p * fpp + (pair ? b / 2 : b);
    const bool lower = s.model == VelodyneModel::Hdl64e && b % 2 == 1;
    const size_t at = size_t(b) * 100;
    put_le(d, at, lower ? 0xddff : 0xeeff, 2);
    put_le(d, at + 2, uint16_t(velo_azimuth(s, firing)), 2);
    const int which = s.mode == 0x39 ? b % 2 : 0;
    for (int ch = 0; ch < 32; ++ch) {
      put_le(d, at + 4 + 3 * ch, velo_raw(firing, which, ch + (lower ? 32 : 0)), 2);
      d[at + 4 + 3 * ch + 2] = char(velo_refl(firing, ch));
    }
  }
  put_le(d, 1200, velo_packet_time(s, p), 4);
  const uint8_t product = s.model == VelodyneModel::Vlp16 ? 0x22 : s.model == VelodyneModel::Vlp32c ? 0x28 : 0x21;
  if (s.model == VelodyneModel::Hdl64e) d[1204] = 'H', d[1205] = char(0x12);  // status bytes, not a mode
  else d[1204] = char(s.mode), d[1205] = char(product);
  return d;
}

// ---------------------------------------------------------------- Hesai

// A Pandar64 capture, encoded from the user manual's packet layout.
struct HesaiSpec {
  uint8_t mode = 0x37;     // 0x37 strongest, 0x38 last, 0x39 dual (last, strongest)
  int step = 20;           // centidegrees between rounds of firing (0.2 deg: 10 Hz)
  int start = 20000;       // azimuth of the first round
  int packets = 10;
  uint8_t unit_mm = 4;     // the header's distance unit
  bool sequence = false;   // the 4-byte UDP sequence after the tail
  uint32_t t0_us = 999900;  // 0.1 ms before the second: the timestamp wraps inside the capture
};

inline constexpr double kHesaiFiringUs = 55.56;
inline int hesai_rounds_per_packet(const HesaiSpec& s) { return s.mode == 0x39 ? 3 : 6; }
inline int hesai_azimuth(const HesaiSpec& s, int round) { return (s.start + round * s.step) % 36000; }
// The timestamp of packet p: its last round's firing.
inline uint32_t hesai_packet_time(const HesaiSpec& s, int p) {
  const int rounds = hesai_rounds_per_packet(s);
  return uint32_t(std::fmod(s.t0_us + std::floor((p * rounds + rounds - 1) * kHesaiFiringUs), 1e6));
}
// Raw distance of (round, block of the pair, channel); 0 = no return.
inline uint16_t hesai_raw(int round, int which, int ch) {
  if ((round * 7 + ch) % 11 == 0) return 0;
  return uint16_t(300 + (round * 53 + ch * 97) % 30000 + which * 211);
}
inline uint8_t hesai_refl(int round, int ch) { return uint8_t((round * 3 + ch * 5) % 256); }

inline std::string hesai_packet(const HesaiSpec& s, int p) {
  std::string d(s.sequence ? 1198 : 1194, '\0');
  d[0] = char(0xee), d[1] = char(0xff), d[2] = 64, d[3] = 6, d[4] = 0, d[5] = char(s.unit_mm);
  d[6] = s.mode == 0x39 ? 2 : 1, d[7] = s.sequence ? 1 : 0;
  const int rounds = hesai_rounds_per_packet(s);
  for (int b = 0; b < 6; ++b) {
    const int round = p * rounds + (rounds == 3 ? b / 2 : b), which = s.mode == 0x39 ? b % 2 : 0;
    const size_t at = 8 + size_t(b) * 194;
    put_le(d, at, uint16_t(hesai_azimuth(s, round)), 2);
    for (int ch = 0; ch < 64; ++ch) {
      put_le(d, at + 2 + 3 * ch, hesai_raw(round, which, ch), 2);
      d[at + 4 + 3 * ch] = char(hesai_refl(round, ch));
    }
  }
  put_le(d, 1172 + 8, 600, 2);  // motor speed, rpm
  put_le(d, 1182, hesai_packet_time(s, p), 4);
  d[1186] = char(s.mode), d[1187] = 0x42;
  const char utc[6] = {26, 12, 25, 14, 30, char(p / 1000)};
  for (int i = 0; i < 6; ++i) d[1188 + size_t(i)] = utc[i];
  if (s.sequence) put_le(d, 1194, uint32_t(p + 1), 4);
  return d;
}

}  // namespace tulip::testing
