// Sensor captures: pcap reading (fragments, link types, damage), Ouster and
// Velodyne packets encoded here from the published layouts and decoded back.
#include <gtest/gtest.h>

#include <random>
#include <thread>
#include <utility>

#include "lidar/formats/capture.h"
#include "lidar/formats/ouster.h"
#include "lidar/formats/pcap.h"
#include "lidar/formats/velodyne.h"
#include "tests/lidar/capture_test_util.h"
#include "tests/lidar/lidar_test_util.h"

using namespace tulip;
using namespace tulip::testing;

namespace {

std::string payload_of(size_t n, int seed) {
  std::string s(n, '\0');
  for (size_t i = 0; i < n; ++i) s[i] = char((i * 131 + size_t(seed) * 7) & 0xff);
  return s;
}

std::vector<UdpDatagram> read_all(const std::string& path, PcapStats* st = nullptr) {
  PcapReader r(path);
  std::vector<UdpDatagram> out;
  UdpDatagram d;
  while (r.next(d)) out.push_back(d);
  if (st) *st = r.stats();
  return out;
}

std::string as_string(const std::vector<uint8_t>& v) { return std::string(v.begin(), v.end()); }

}  // namespace

// ------------------------------------------------------------------ pcap

TEST(PcapReader, ReadsEthernetVlanAndLinuxCookedLinks) {
  Scratch dir;
  for (uint32_t link : {kLinkEthernet, kLinkLinuxSll}) {
    PcapBuilder b(link);
    b.datagram(payload_of(100, 1), 7502, 1000000123000ull);
    b.vlan = link == kLinkEthernet;
    b.datagram(payload_of(3000, 2), 2368, 1000000456000ull);  // fragmented at the 1500-byte MTU
    write_bytes(dir / "a.pcap", b.bytes);
    PcapStats st;
    const auto d = read_all(dir / "a.pcap", &st);
    ASSERT_EQ(d.size(), 2u) << link;
    EXPECT_EQ(as_string(d[0].payload), payload_of(100, 1));
    EXPECT_EQ(d[0].dst_port, 7502);
    EXPECT_EQ(d[0].src_port, 7000);
    EXPECT_EQ(d[0].src_ip, 0xc0a80164u);
    EXPECT_EQ(d[0].time_ns, 1000000123000ull);
    EXPECT_EQ(as_string(d[1].payload), payload_of(3000, 2));
    EXPECT_EQ(d[1].dst_port, 2368);
    EXPECT_EQ(d[1].time_ns, 1000000456000ull);
    EXPECT_EQ(st.reassembled, 1u);
    EXPECT_EQ(st.fragments, 3u);
    EXPECT_EQ(st.fragments_dropped, 0u);
  }
}

TEST(PcapWriting, HeadersAndRecordsMakeACaptureLibpcapReads) {
  Scratch dir;
  std::string cap = pcap_file_header();
  const std::string frame = ethernet_header() + ipv4_packet(udp_datagram(payload_of(1206, 3), 2368), 9);
  cap += pcap_record(frame, 1700000000123456789ull);        // stamps keep microseconds
  cap += pcap_record(frame, 1700000000200000000ull, 30);    // cut inside the IPv4 header
  write_bytes(dir / "w.pcap", cap);
  PcapStats st;
  const auto d = read_all(dir / "w.pcap", &st);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(as_string(d[0].payload), payload_of(1206, 3));
  EXPECT_EQ(d[0].dst_port, 2368);
  EXPECT_EQ(d[0].dst_ip, 0xc0a80101u);
  EXPECT_EQ(d[0].time_ns, 1700000000123456000ull);
  EXPECT_EQ(st.records, 2u);
  EXPECT_EQ(st.malformed, 1u);
}

TEST(PcapReader, ReassemblesFragmentsOutOfOrderAndOverlapping) {
  Scratch dir;
  PcapBuilder b;
  b.mtu = 200;
  b.datagram(payload_of(1000, 3), 7502, 1000, /*reverse_fragments=*/true);
  // Hand-made: three fragments, the middle one sent twice and overlapping the first.
  const std::string u = udp_datagram(payload_of(40, 4), 7503);  // 48 bytes
  b.record(b.link_header() + ipv4_packet(u.substr(16, 16), 9, true, 16), 2000);
  b.record(b.link_header() + ipv4_packet(u.substr(0, 24), 9, true, 0), 2000);
  b.record(b.link_header() + ipv4_packet(u.substr(8, 24), 9, true, 8), 2000);
  b.record(b.link_header() + ipv4_packet(u.substr(32), 9, false, 32), 2000);
  write_bytes(dir / "a.pcap", b.bytes);
  PcapStats st;
  const auto d = read_all(dir / "a.pcap", &st);
  ASSERT_EQ(d.size(), 2u);
  EXPECT_EQ(as_string(d[0].payload), payload_of(1000, 3));
  EXPECT_EQ(as_string(d[1].payload), payload_of(40, 4));
  EXPECT_EQ(st.reassembled, 2u);
  EXPECT_EQ(st.fragments_dropped, 0u);
}

TEST(PcapReader, DropsAndCountsBadFragments) {
  Scratch dir;
  PcapBuilder b;
  const std::string u = udp_datagram(payload_of(100, 5), 7502);
  auto frag = [&](uint16_t id, size_t off, size_t len, bool more) {
    b.record(b.link_header() + ipv4_packet(u.substr(off, len), id, more, off), 10);
  };
  frag(1, 0, 20, true);  // not a multiple of 8 with more to come
  frag(2, 0, 24, true), frag(2, 48, 60, false);   // middle never arrives
  frag(3, 0, 24, true), frag(3, 24, 84, false), frag(3, 24, 40, false);  // two different ends: the second is bad
  frag(4, 0, 56, true), frag(4, 24, 24, false);   // an end before data already received
  b.record(b.link_header() + ipv4_packet(std::string(16, 'x'), 5, true, 65528), 10);  // past 64 KiB
  b.datagram(payload_of(64, 6), 7502, 20);        // a good one still comes through
  write_bytes(dir / "a.pcap", b.bytes);
  PcapStats st;
  const auto d = read_all(dir / "a.pcap", &st);
  // Datagram 3 completes at its first end (a whole datagram); the second end then starts a bad one.
  ASSERT_EQ(d.size(), 2u);
  EXPECT_EQ(as_string(d[0].payload), payload_of(100, 5));
  EXPECT_EQ(as_string(d[1].payload), payload_of(64, 6));
  EXPECT_EQ(st.fragments_dropped, 5u);  // 1, 2 (at the end), 3's stray end, 4, 5
}

TEST(PcapReader, PendingFragmentsStayBounded) {
  Scratch dir;
  PcapBuilder b;
  const std::string u = udp_datagram(payload_of(100, 7), 7502);
  for (uint16_t id = 0; id < 300; ++id)
    b.record(b.link_header() + ipv4_packet(u.substr(0, 56), id, true, 0), 10);  // first halves only
  b.datagram(payload_of(10, 8), 7502, 20);
  write_bytes(dir / "a.pcap", b.bytes);
  PcapStats st;
  const auto d = read_all(dir / "a.pcap", &st);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(st.fragments, 300u);
  EXPECT_EQ(st.fragments_dropped, 300u);  // 236 evicted on the way, 64 never completed
}

TEST(PcapReader, SkipsWhatIsNotUdpOverIpv4) {
  Scratch dir;
  PcapBuilder b;
  const std::string eth = b.link_header();
  b.record(eth + ipv4_packet(std::string(20, 't'), 1, false, 0, /*TCP*/ 6), 1);
  b.record(eth.substr(0, 12) + std::string("\x08\x06", 2) + std::string(28, 'a'), 2);   // ARP
  b.record(eth + ipv4_packet(udp_datagram(payload_of(50, 9), 7502), 2, false, 0), 3, 40);  // cut by snaplen
  std::string bad_udp = udp_datagram(payload_of(20, 9), 7502);
  put_be(bad_udp, 4, 500, 2);  // UDP length beyond the datagram
  b.record(eth + ipv4_packet(bad_udp, 3, false, 0), 4);
  b.record(std::string(5, 'z'), 5);  // shorter than an Ethernet header
  b.datagram(payload_of(30, 10), 7502, 6);
  write_bytes(dir / "a.pcap", b.bytes);
  PcapStats st;
  const auto d = read_all(dir / "a.pcap", &st);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(as_string(d[0].payload), payload_of(30, 10));
  EXPECT_EQ(st.records, 6u);
  EXPECT_EQ(st.not_udp, 2u);
  EXPECT_EQ(st.malformed, 3u);
}

TEST(PcapReader, DamagedFilesAreDataErrorsNamingTheFile) {
  Scratch dir;
  PcapBuilder b;
  b.datagram(payload_of(3000, 11), 7502, 1000);
  const std::string good = b.bytes;
  auto expect_bad = [&](const std::string& name, const std::string& bytes, const std::string& what) {
    write_bytes(dir / name, bytes);
    expect_error([&] { read_all(dir / name); }, dir / name, what);
  };
  expect_bad("empty.pcap", "", "cannot read as a pcap/pcapng capture");
  expect_bad("garbage.pcap", payload_of(500, 12), "cannot read as a pcap/pcapng capture");
  expect_bad("cut_header.pcap", good.substr(0, 10), "cannot read as a pcap/pcapng capture");
  expect_bad("cut_record.pcap", good.substr(0, good.size() - 100), "truncated");
  expect_bad("cut_record_header.pcap", good + std::string(7, '\0'), "truncated");
  std::string wifi = good;
  put_le(wifi, 20, 105, 4);  // 802.11
  expect_bad("wifi.pcap", wifi, "link type 105");
  expect_error([&] { read_all(dir / "missing.pcap"); }, dir / "missing.pcap", "cannot open: No such file");
  // Frames larger than the reader's buffer read the same (records straddle its refills).
  PcapBuilder big;
  for (int i = 0; i < 2000; ++i) big.datagram(payload_of(1206, i), 2368, 1000 * uint64_t(i));
  write_bytes(dir / "big.pcap", big.bytes);
  const auto all = read_all(dir / "big.pcap");
  ASSERT_EQ(all.size(), 2000u);
  for (int i : {0, 869, 870, 1999}) EXPECT_EQ(as_string(all[size_t(i)].payload), payload_of(1206, i)) << i;
}

TEST(PcapReader, NeverCrashesOnDamagedBytes) {
  Scratch dir;
  PcapBuilder b;
  b.mtu = 300;
  for (int i = 0; i < 6; ++i) b.datagram(payload_of(700 + size_t(i) * 50, i), 7502, 1000 * uint64_t(i));
  std::mt19937 rng(42);
  const std::string path = dir / "fuzz.pcap";
  int errors = 0;
  for (int round = 0; round < 250; ++round) {
    std::string bytes = b.bytes;
    const int flips = 1 + int(rng() % 8);
    for (int f = 0; f < flips; ++f) bytes[24 + rng() % (bytes.size() - 24)] = char(rng());
    if (round % 5 == 0) bytes.resize(24 + rng() % (bytes.size() - 24));
    write_bytes(path, bytes);
    try {
      read_all(path);
    } catch (const DataError& e) {
      ++errors;
      EXPECT_NE(std::string(e.what()).find(path), std::string::npos);
    }
  }
  EXPECT_GT(errors, 0);
}

// ------------------------------------------------------------------ Ouster metadata

TEST(OusterMetadata, ReadsTheThreeLayouts) {
  Scratch dir;
  OusterSpec s(OusterProfile::Single, 16);
  s.origin_z_mm = 5;
  write_bytes(dir / "flat.json", ouster_meta_json(s, MetaLayout::Flat));
  write_bytes(dir / "nested.json", ouster_meta_json(s, MetaLayout::Nested));
  for (const char* name : {"flat.json", "nested.json"}) {
    const OusterMetadata m = read_ouster_metadata(dir / name);
    EXPECT_EQ(m.profile, OusterProfile::Single) << name;
    EXPECT_EQ(m.pixels_per_column, 16);
    EXPECT_EQ(m.columns_per_frame, 512);
    EXPECT_EQ(m.columns_per_packet, 16);
    EXPECT_EQ(m.pixel_shift_by_row, s.shift);
    EXPECT_EQ(m.altitude_deg, s.alt);
    EXPECT_EQ(m.azimuth_deg, s.az);
    EXPECT_EQ(m.beam_origin_mm, 15.806);
    EXPECT_EQ(m.beam_origin_z_mm, std::string(name) == "nested.json" ? 5.0 : 0.0);
    EXPECT_EQ(m.lidar_to_sensor, s.T);
    EXPECT_EQ(m.udp_port_lidar, 7502);
    EXPECT_TRUE(m.defaulted.empty());
    EXPECT_EQ(ouster_packet_bytes(m), 32 + 16 * (12 + 16 * 12) + 32u);
  }
  write_bytes(dir / "old.json", ouster_meta_json(s, MetaLayout::OldFlat));
  const OusterMetadata m = read_ouster_metadata(dir / "old.json");
  EXPECT_EQ(m.profile, OusterProfile::Legacy);
  EXPECT_EQ(m.pixel_shift_by_row, s.shift);  // Ouster's default stagger for 512 columns
  EXPECT_EQ(m.beam_origin_mm, 12.163);
  EXPECT_EQ(m.lidar_to_sensor, s.T);
  EXPECT_EQ(m.column_first, 0);
  EXPECT_EQ(m.column_last, 511);
  EXPECT_EQ(m.defaulted, (std::vector<std::string>{"data_format", "lidar_origin_to_beam_origin_mm",
                                                   "lidar_to_sensor_transform"}));
  EXPECT_EQ(ouster_packet_bytes(m), 16 * (16 + 16 * 12 + 4u));
}

TEST(OusterMetadata, BadFieldsNameTheFileAndTheField) {
  Scratch dir;
  const OusterSpec s(OusterProfile::LowData, 8);
  const std::string good = ouster_meta_json(s, MetaLayout::Flat);
  auto expect_bad = [&](const std::string& text, const std::string& field) {
    write_bytes(dir / "m.json", text);
    expect_error([&] { read_ouster_metadata(dir / "m.json"); }, dir / "m.json", field);
  };
  auto replace = [&](const std::string& from, const std::string& to) {
    std::string t = good;
    const size_t at = t.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    return t.replace(at, from.size(), to);
  };
  expect_bad(replace("\"beam_azimuth_angles\"", "\"beam_azimuth\""), "`beam_azimuth_angles` is missing");
  expect_bad(replace("\"pixels_per_column\": 8", "\"pixels_per_column\": 16"),
             "`pixels_per_column` is 16 but beam_altitude_angles has 8 beams");
  expect_bad(replace("\"pixel_shift_by_row\": [9, ", "\"pixel_shift_by_row\": ["), "`pixel_shift_by_row` has 7 entries");
  expect_bad(replace("\"beam_altitude_angles\": [20.5, ", "\"beam_altitude_angles\": ["), "`beam_azimuth_angles` has 8");
  expect_bad(replace("RNG15_RFL8_NIR8", "RNG99"), "`udp_profile_lidar`");
  expect_bad(replace("\"columns_per_frame\": 512", "\"columns_per_frame\": 1024"), "`columns_per_frame`");
  expect_bad(replace("\"column_window\": [0, 511]", "\"column_window\": [0, 900]"), "`column_window`");
  expect_bad(replace("\"lidar_to_sensor_transform\": [-1, 0", "\"lidar_to_sensor_transform\": [\"a\", 0"),
             "`lidar_to_sensor_transform` is not a number");
  expect_bad(replace("\"lidar_origin_to_beam_origin_mm\"", "\"origin\""), "`lidar_origin_to_beam_origin_mm`");
  expect_bad(replace("\"lidar_mode\": \"512x10\"", "\"lidar_mode\": \"300x10\""), "`lidar_mode`");
  expect_bad(good.substr(0, 50), "not valid JSON");
  expect_bad("[1, 2]", "not a JSON object");
  // The old flat layout only knows beams and mode; pixels_per_column follows the beams.
  std::string old = ouster_meta_json(s, MetaLayout::OldFlat);
  expect_bad(old.replace(old.find("\"lidar_mode\""), 12, "\"mode\""), "`lidar_mode` is missing");
  expect_error([&] { read_ouster_metadata(dir / "none.json"); }, dir / "none.json", "");
}

// ------------------------------------------------------------------ Ouster captures

namespace {

struct OusterCase {
  OusterSpec spec;
  MetaLayout layout;
};

// Frame 7 arrives from its middle (incomplete), 8 and 9 whole; IMU packets
// on 7503 and one short packet on the lidar port are mixed in.
std::string ouster_capture(const OusterSpec& s) {
  PcapBuilder b;
  uint64_t t = 1700000000000000000ull;
  for (int frame = 7; frame <= 9; ++frame)
    for (int c0 = frame == 7 ? s.W / 2 : 0; c0 < s.W; c0 += s.cpp) {
      const auto px = [&](int r, int c) { return ouster_scene(s.profile, frame, r, c); };
      b.datagram(ouster_packet(s, frame, c0, px), uint16_t(s.port), t += 1000000);
      if (c0 % (s.cpp * 8) == 0) b.datagram(std::string(48, 'i'), 7503, t += 1000);
      if (frame == 8 && c0 == s.cpp * 3) b.datagram(std::string(100, 'x'), uint16_t(s.port), t += 1000);
    }
  return b.bytes;
}

void expect_ouster_frame(const OusterSpec& s, int frame, const CaptureFrame& f) {
  ASSERT_EQ(f.frame_id, uint64_t(frame));
  ASSERT_EQ(f.image.rows, s.H);
  ASSERT_EQ(f.image.cols, s.W);
  EXPECT_EQ(f.timestamp_ns, ouster_column_time(frame, s.first, s.W));
  size_t k = 0;
  for (int r = 0; r < s.H; ++r)
    for (int j = 0; j < s.W; ++j) {
      const int c = ((j - s.shift[r]) % s.W + s.W) % s.W;  // measurement id shown in column j
      const bool in = s.first <= c && c <= s.last;
      const OusterPixel px = in ? ouster_scene(s.profile, frame, r, c) : OusterPixel{};
      ASSERT_EQ(f.image.range[size_t(r) * s.W + j], float(px.range_mm / 1000.0)) << r << " " << j;
      ASSERT_EQ(f.image.intensity[size_t(r) * s.W + j], float(px.refl)) << r << " " << j;
      if (px.range_mm == 0) continue;
      ASSERT_LT(k, f.cloud.size());
      const auto want = ouster_xyz(s, r, c, px.range_mm);
      const Point& p = f.cloud.points[k];
      ASSERT_NEAR(p.x, want[0], 1e-5) << r << " " << c;
      ASSERT_NEAR(p.y, want[1], 1e-5);
      ASSERT_NEAR(p.z, want[2], 1e-5);
      ASSERT_EQ(p.intensity, float(px.refl));
      ASSERT_EQ(f.cloud.ring[k], r);
      const double dt = double(ouster_column_time(frame, c, s.W) - ouster_column_time(frame, s.first, s.W)) * 1e-9;
      ASSERT_EQ(f.cloud.time[k], float(dt));
      ++k;
    }
  EXPECT_EQ(k, f.cloud.size());
}

std::vector<CaptureFrame> read_frames(const std::string& pcap, CaptureOptions opt, CaptureStats* st = nullptr) {
  std::vector<CaptureFrame> frames;
  const CaptureStats s = read_capture(pcap, opt, [&](CaptureFrame& f) {
    frames.push_back(std::move(f));
    return true;
  });
  if (st) *st = s;
  return frames;
}

}  // namespace

TEST(OusterCapture, EveryProfileAndLayoutDecodesExactly) {
  Scratch dir;
  std::vector<OusterCase> cases;
  for (OusterProfile p : {OusterProfile::Legacy, OusterProfile::Single, OusterProfile::Dual, OusterProfile::LowData})
    for (MetaLayout l : {MetaLayout::Flat, MetaLayout::Nested}) cases.push_back({OusterSpec(p, p == OusterProfile::Dual ? 16 : 8), l});
  OusterCase old{OusterSpec(OusterProfile::Legacy, 8), MetaLayout::OldFlat};
  old.spec.origin_mm = 12.163;
  cases.push_back(old);
  cases[3].spec.origin_z_mm = 4.5;  // nested single: a beam origin off the plane
  for (const OusterCase& c : cases) {
    SCOPED_TRACE(std::string(ouster_profile_name(c.spec.profile)) + " layout " + std::to_string(int(c.layout)));
    write_bytes(dir / "meta.json", ouster_meta_json(c.spec, c.layout));
    write_bytes(dir / "cap.pcap", ouster_capture(c.spec));
    CaptureOptions opt;
    opt.ouster_metadata = dir / "meta.json";
    CaptureStats st;
    const auto frames = read_frames(dir / "cap.pcap", opt, &st);
    ASSERT_EQ(frames.size(), 2u);
    EXPECT_EQ(st.frames_complete, 2u);
    EXPECT_EQ(st.frames_incomplete, 1u);
    EXPECT_EQ(st.packets_skipped, 1u);
    EXPECT_EQ(st.packets_used, size_t(c.spec.W / c.spec.cpp) * 5 / 2);
    EXPECT_GT(st.packets_other_port, 0u);
    EXPECT_EQ(st.pcap.fragments_dropped, 0u);
    expect_ouster_frame(c.spec, 8, frames[0]);
    expect_ouster_frame(c.spec, 9, frames[1]);
  }
}

TEST(OusterCapture, ColumnWindowAndInvalidColumns) {
  Scratch dir;
  OusterSpec s(OusterProfile::Single, 8);
  s.first = 96, s.last = 399;
  write_bytes(dir / "meta.json", ouster_meta_json(s, MetaLayout::Nested));
  PcapBuilder b;
  for (int frame = 8; frame <= 10; ++frame)
    for (int c0 = 0; c0 < s.W; c0 += s.cpp) {
      // Blank columns outside the window, as the sensor sends them; frame 10 loses column 200.
      auto px = [&](int r, int c) { return c < s.first || c > s.last ? OusterPixel{} : ouster_scene(s.profile, frame, r, c); };
      auto valid = [&](int c) { return c >= s.first && c <= s.last && !(frame == 10 && c == 200); };
      b.datagram(ouster_packet(s, frame, c0, px, valid), 7502, 1000);
    }
  write_bytes(dir / "cap.pcap", b.bytes);
  CaptureOptions opt;
  opt.ouster_metadata = dir / "meta.json";
  CaptureStats st;
  const auto frames = read_frames(dir / "cap.pcap", opt, &st);
  ASSERT_EQ(frames.size(), 2u);
  EXPECT_EQ(st.frames_incomplete, 1u);
  EXPECT_EQ(st.columns_invalid, 1u);
  expect_ouster_frame(s, 8, frames[0]);
  expect_ouster_frame(s, 9, frames[1]);
}

TEST(OusterCapture, PacketsThatFitNothingAreAnError) {
  Scratch dir;
  const OusterSpec s(OusterProfile::LowData, 8);
  write_bytes(dir / "meta.json", ouster_meta_json(s, MetaLayout::Flat));
  CaptureOptions opt;
  opt.ouster_metadata = dir / "meta.json";
  // Packets of another profile: the metadata does not describe this capture.
  OusterSpec other = s;
  other.profile = OusterProfile::Single;
  PcapBuilder b;
  for (int c0 = 0; c0 < s.W; c0 += s.cpp)
    b.datagram(ouster_packet(other, 1, c0, [&](int r, int c) { return ouster_scene(other.profile, 1, r, c); }), 7502, 1);
  write_bytes(dir / "cap.pcap", b.bytes);
  expect_error([&] { read_frames(dir / "cap.pcap", opt); }, dir / "cap.pcap", "768-byte RNG15_RFL8_NIR8");
  // Nothing on the lidar port at all.
  PcapBuilder imu;
  imu.datagram(std::string(48, 'i'), 7503, 1);
  write_bytes(dir / "imu.pcap", imu.bytes);
  expect_error([&] { read_frames(dir / "imu.pcap", opt); }, dir / "imu.pcap", "no packets on UDP port 7502");
  // A truncated capture fails as a whole, naming it.
  write_bytes(dir / "cut.pcap", ouster_capture(s).substr(0, 5000));
  expect_error([&] { read_frames(dir / "cut.pcap", opt); }, dir / "cut.pcap", "truncated");
  // Neither sensor, or both: a usage error.
  EXPECT_THROW(read_frames(dir / "cap.pcap", CaptureOptions{}), UsageError);
  opt.sensor = "vlp16";
  EXPECT_THROW(read_frames(dir / "cap.pcap", opt), UsageError);
}

TEST(OusterCapture, StreamsFramesAndStopsWhenAsked) {
  Scratch dir;
  const OusterSpec s(OusterProfile::LowData, 8);
  write_bytes(dir / "meta.json", ouster_meta_json(s, MetaLayout::Flat));
  write_bytes(dir / "cap.pcap", ouster_capture(s));
  CaptureOptions opt;
  opt.ouster_metadata = dir / "meta.json";
  int seen = 0;
  const CaptureStats st = read_capture(dir / "cap.pcap", opt, [&](CaptureFrame& f) {
    EXPECT_EQ(f.frame_id, 8u);
    ++seen;
    return false;
  });
  EXPECT_EQ(seen, 1);
  EXPECT_TRUE(st.stopped_early);
}

// ------------------------------------------------------------------ Velodyne

namespace {

struct ExpectedPoint {
  double x, y, z, t_us;
  float refl;
  int ring;
};

double channel_us(VelodyneModel m, int ch) {
  switch (m) {
    case VelodyneModel::Vlp16: return (ch / 16) * 55.296 + (ch % 16) * 2.304;
    case VelodyneModel::Vlp32c: return (ch / 2) * 2.304;
    case VelodyneModel::Hdl32e: return ch * 1.152;
    case VelodyneModel::Hdl64e: return 0;
  }
  return 0;
}

// The points of each revolution, straight from the generator's firings.
std::vector<std::vector<ExpectedPoint>> expected_revolutions(const VeloSpec& s, Echo echo) {
  const VelodyneCalibration cal = velodyne_default_calibration(s.model);
  const bool vlp16 = s.model == VelodyneModel::Vlp16, dual = s.mode == 0x39;
  const int fpp = velo_firings_per_packet(s), lasers = velodyne_lasers(s.model);
  const double block_us = velo_block_us(s.model), pi = 3.14159265358979323846;
  std::vector<int> ring(size_t(lasers), 0);
  for (int a = 0; a < lasers; ++a)
    for (int b = 0; b < lasers; ++b)
      ring[size_t(a)] += cal.elevation_deg[b] < cal.elevation_deg[a] || (cal.elevation_deg[b] == cal.elevation_deg[a] && b < a);
  std::vector<std::vector<ExpectedPoint>> revs(1);
  double prev = -1;
  for (int p = 0; p < s.packets; ++p)
    for (int b = 0; b < 12; ++b) {
      if (dual && (b % 2 == 1) != (echo == Echo::Strongest)) continue;
      const int f_in = fpp == 6 ? b / 2 : b, firing = p * fpp + f_in;
      const bool lower = s.model == VelodyneModel::Hdl64e && b % 2 == 1;
      const double A = velo_azimuth(s, firing);
      for (int seq = 0; seq < (vlp16 ? 2 : 1); ++seq) {
        const double unit = std::fmod(A + s.step * seq * 0.5, 36000.0);
        if (prev >= 0 && unit < prev - 18000) revs.emplace_back();
        prev = unit;
        for (int ch = vlp16 ? seq * 16 : 0; ch < (vlp16 ? seq * 16 + 16 : 32); ++ch) {
          const int laser = (lower ? 32 : 0) + (vlp16 ? ch % 16 : ch);
          const uint16_t raw = velo_raw(firing, dual ? b % 2 : 0, ch + (lower ? 32 : 0));
          if (raw == 0) continue;
          const double t_in = channel_us(s.model, ch);
          double az = std::fmod((A + s.step * t_in / block_us) / 100 - cal.azimuth_offset_deg[laser], 360.0);
          if (az < 0) az += 360;
          const double d = raw * cal.distance_unit_m, e = cal.elevation_deg[laser] * pi / 180, a = az * pi / 180;
          const double t_us = s.t0_us + std::floor(p * fpp * block_us) + f_in * block_us + t_in;
          revs.back().push_back({d * std::cos(e) * std::cos(a), -d * std::cos(e) * std::sin(a), d * std::sin(e), t_us,
                                 float(velo_refl(firing, ch)), ring[size_t(laser)]});
        }
      }
    }
  return revs;
}

// A frame's points against the expected ones, in order; times from the first.
void expect_points(const CaptureFrame& f, const std::vector<ExpectedPoint>& want) {
  ASSERT_EQ(f.cloud.size(), want.size());
  ASSERT_EQ(f.cloud.ring.size(), want.size());
  for (size_t i = 0; i < want.size(); ++i) {
    const Point& p = f.cloud.points[i];
    ASSERT_NEAR(p.x, want[i].x, 1e-4) << i;
    ASSERT_NEAR(p.y, want[i].y, 1e-4) << i;
    ASSERT_NEAR(p.z, want[i].z, 1e-4) << i;
    ASSERT_EQ(p.intensity, want[i].refl) << i;
    ASSERT_EQ(f.cloud.ring[i], want[i].ring) << i;
    ASSERT_NEAR(f.cloud.time[i], (want[i].t_us - want[0].t_us) * 1e-6, 1e-7) << i;
  }
}

// The frame's image against one made of the expected points: rings x cols,
// top beam first, the nearest return per azimuth bin (rear at column 0).
void expect_image(const CaptureFrame& f, const std::vector<ExpectedPoint>& want, int rings, int cols) {
  ASSERT_EQ(f.image.rows, rings);
  ASSERT_EQ(f.image.cols, cols);
  RangeImage img(rings, cols);
  for (const ExpectedPoint& e : want) {
    const double az = std::fmod(std::atan2(-e.y, e.x) * 180 / 3.14159265358979323846 + 360, 360.0);
    const int col = std::min(cols - 1, int(std::fmod(az + 180, 360.0) / 360 * cols + 1e-6));
    float& r = img.range[size_t(rings - 1 - e.ring) * size_t(cols) + size_t(col)];
    const float d = float(std::sqrt(e.x * e.x + e.y * e.y + e.z * e.z));
    if (r == 0 || d < r) r = d;
  }
  size_t differ = 0;
  for (size_t i = 0; i < img.size(); ++i) differ += std::abs(img.range[i] - f.image.range[i]) > 1e-4f;
  EXPECT_LE(differ, img.size() / 1000) << differ;
}

// `packets` data packets to port 2368, packet `skip_packet` lost, with
// another port's packets among them (position or GPS packets).
std::string data_capture(int packets, const std::function<std::string(int)>& packet, uint64_t t0_ns, uint64_t step_ns,
                         int skip_packet, uint16_t other_port) {
  PcapBuilder b;
  for (int p = 0; p < packets; ++p) {
    if (p == skip_packet) continue;
    b.datagram(packet(p), 2368, t0_ns + uint64_t(p) * step_ns);
    if (p % 50 == 0) b.datagram(std::string(512, 'g'), other_port, 1);
  }
  return b.bytes;
}

std::string velodyne_capture(const VeloSpec& s, int skip_packet = -1) {
  return data_capture(s.packets, [&](int p) { return velodyne_packet(s, p); }, 1600000000000000000ull, 1000000,
                      skip_packet, 8308);
}

VeloSpec velo_spec(VelodyneModel m, uint8_t mode) {
  VeloSpec s;
  s.model = m, s.mode = mode;
  s.step = m == VelodyneModel::Vlp16 ? 40 : m == VelodyneModel::Vlp32c ? 20 : 17;
  const int firings = (16000 + 36000 + 18000) / s.step;  // 200 deg to 360, a revolution, half of one
  s.packets = firings / velo_firings_per_packet(s);
  return s;
}

}  // namespace

TEST(VelodyneCapture, EveryModelAndReturnModeDecodesExactly) {
  Scratch dir;
  struct Case {
    VelodyneModel model;
    uint8_t mode;
    Echo echo;
  };
  std::vector<Case> cases;
  for (VelodyneModel m : {VelodyneModel::Vlp16, VelodyneModel::Vlp32c, VelodyneModel::Hdl32e}) {
    cases.push_back({m, 0x37, Echo::Strongest});
    cases.push_back({m, 0x38, Echo::Strongest});
    cases.push_back({m, 0x39, Echo::Strongest});
    cases.push_back({m, 0x39, Echo::Last});
  }
  cases.push_back({VelodyneModel::Hdl64e, 0x37, Echo::Strongest});
  for (const Case& c : cases) {
    SCOPED_TRACE(std::string(velodyne_model_name(c.model)) + " mode " + std::to_string(c.mode) + " echo " +
                 std::to_string(int(c.echo)));
    const VeloSpec s = velo_spec(c.model, c.mode);
    write_bytes(dir / "v.pcap", velodyne_capture(s));
    CaptureOptions opt;
    opt.sensor = c.model == VelodyneModel::Vlp16 ? "vlp16" : c.model == VelodyneModel::Vlp32c ? "vlp32c"
                          : c.model == VelodyneModel::Hdl32e ? "hdl32" : "hdl64";
    opt.echo = c.echo;
    CaptureStats st;
    const auto frames = read_frames(dir / "v.pcap", opt, &st);
    ASSERT_EQ(frames.size(), 1u);
    EXPECT_EQ(st.frames_incomplete, 2u);  // the capture starts and ends mid-revolution
    EXPECT_EQ(st.packets_used, size_t(s.packets));
    const auto revs = expected_revolutions(s, c.echo);
    ASSERT_EQ(revs.size(), 3u);
    const std::vector<ExpectedPoint>& want = revs[1];
    const CaptureFrame& f = frames[0];
    EXPECT_EQ(f.frame_id, 1u);
    expect_points(f, want);
    const int lasers = velodyne_lasers(c.model);
    expect_image(f, want, lasers, c.model == VelodyneModel::Vlp16 || c.model == VelodyneModel::Vlp32c ? 1800 : 2048);
    // Clouds only: the same points, no image.
    opt.image = false;
    const auto clouds = read_frames(dir / "v.pcap", opt);
    ASSERT_EQ(clouds.size(), 1u);
    EXPECT_EQ(clouds[0].image.size(), 0u);
    ASSERT_EQ(clouds[0].cloud.size(), f.cloud.size());
    for (size_t i = 0; i < f.cloud.size(); ++i) {
      const Point &p = clouds[0].cloud.points[i], &q = f.cloud.points[i];
      ASSERT_TRUE(p.x == q.x && p.y == q.y && p.z == q.z && p.intensity == q.intensity) << i;
    }
    EXPECT_EQ(clouds[0].cloud.ring, f.cloud.ring);
    EXPECT_EQ(clouds[0].cloud.time, f.cloud.time);
  }
}

TEST(VelodyneCapture, LostPacketOrOtherModelIsCaught) {
  Scratch dir;
  const VeloSpec s = velo_spec(VelodyneModel::Vlp16, 0x37);
  CaptureOptions opt;
  opt.sensor = "vlp16";
  write_bytes(dir / "lost.pcap", velodyne_capture(s, s.packets / 2));  // inside the full revolution
  CaptureStats st;
  EXPECT_TRUE(read_frames(dir / "lost.pcap", opt, &st).empty());
  EXPECT_EQ(st.frames_incomplete, 3u);

  write_bytes(dir / "v.pcap", velodyne_capture(s));
  opt.sensor = "hdl32";
  expect_error([&] { read_frames(dir / "v.pcap", opt); }, dir / "v.pcap", "product 0x22 (VLP-16), not a HDL-32E");
  opt.sensor = "vlp99";
  EXPECT_THROW(read_frames(dir / "v.pcap", opt), UsageError);

  // Damaged packets are skipped and counted, not fatal.
  PcapBuilder b;
  for (int p = 0; p < s.packets; ++p) {
    std::string pkt = velodyne_packet(s, p);
    if (p == 3) pkt.resize(1000);
    if (p == 4) pkt[1204] = 0x10;      // unknown return mode
    if (p == 5) put_le(pkt, 100, 0x1234, 2);  // a bad block flag
    b.datagram(pkt, 2368, 1);
  }
  write_bytes(dir / "damaged.pcap", b.bytes);
  opt.sensor = "vlp16";
  read_frames(dir / "damaged.pcap", opt, &st);
  EXPECT_EQ(st.packets_skipped, 2u);
  EXPECT_EQ(st.frames_complete, 1u);  // the damage is before the full revolution
}

TEST(VelodyneCalibration, TableFilesAndTheirErrors) {
  Scratch dir;
  std::vector<double> elev;
  for (int i = 0; i < 64; ++i) elev.push_back(-24.0 + i * 0.4);
  write_bytes(dir / "cal.json", "{\"elevation_deg\": " + json_array(elev) + ", \"distance_unit_m\": 0.002}");
  const VelodyneCalibration c = read_velodyne_calibration(dir / "cal.json", VelodyneModel::Hdl64e);
  EXPECT_EQ(c.elevation_deg, elev);
  EXPECT_EQ(c.azimuth_offset_deg, std::vector<double>(64, 0.0));
  write_bytes(dir / "short.json", "{\"elevation_deg\": [1, 2, 3]}");
  expect_error([&] { read_velodyne_calibration(dir / "short.json", VelodyneModel::Hdl64e); }, dir / "short.json",
               "`elevation_deg` must be an array of 64");
  write_bytes(dir / "none.json", "{}");
  expect_error([&] { read_velodyne_calibration(dir / "none.json", VelodyneModel::Vlp16); }, dir / "none.json",
               "`elevation_deg` is missing");
  write_bytes(dir / "unit.json", "{\"elevation_deg\": " + json_array(std::vector<double>(16, 1.0)) +
                                     ", \"distance_unit_m\": 5}");
  expect_error([&] { read_velodyne_calibration(dir / "unit.json", VelodyneModel::Vlp16); }, dir / "unit.json",
               "`distance_unit_m`");
  // Offsets no sensor has (a turn, a kilometre) are refused, not decoded into points.
  const std::string sixteen = json_array(std::vector<double>(16, 1.0));
  write_bytes(dir / "turn.json", "{\"elevation_deg\": " + sixteen + ", \"azimuth_offset_deg\": " +
                                     json_array(std::vector<double>(16, 400.0)) + "}");
  expect_error([&] { read_velodyne_calibration(dir / "turn.json", VelodyneModel::Vlp16); }, dir / "turn.json",
               "`azimuth_offset_deg` has an entry outside [-180, 180]");
  write_bytes(dir / "far.json", "{\"elevation_deg\": " + sixteen + ", \"distance_offset_m\": " +
                                    json_array(std::vector<double>(16, -1e3)) + "}");
  expect_error([&] { read_velodyne_calibration(dir / "far.json", VelodyneModel::Vlp16); }, dir / "far.json",
               "`distance_offset_m` has an entry outside [-10, 10] m");
  // The nominal HDL-64E table is monotonic: ring order = laser order, lowest beam = ring 0.
  const VelodyneCalibration d = velodyne_default_calibration(VelodyneModel::Hdl64e);
  EXPECT_DOUBLE_EQ(d.elevation_deg.front(), 2.0);
  EXPECT_NEAR(d.elevation_deg[31], -8.333, 1e-3);
  EXPECT_NEAR(d.elevation_deg.back(), -24.33, 1e-9);
}

// ------------------------------------------------------------ pending frames

namespace {

void expect_same_frame(const CaptureFrame& a, const CaptureFrame& b) {
  EXPECT_EQ(a.frame_id, b.frame_id);
  EXPECT_EQ(a.timestamp_ns, b.timestamp_ns);
  ASSERT_EQ(a.cloud.size(), b.cloud.size());
  for (size_t i = 0; i < a.cloud.size(); ++i) {
    const Point &p = a.cloud.points[i], &q = b.cloud.points[i];
    ASSERT_TRUE(p.x == q.x && p.y == q.y && p.z == q.z && p.intensity == q.intensity) << i;
  }
  EXPECT_EQ(a.cloud.ring, b.cloud.ring);
  EXPECT_EQ(a.cloud.time, b.cloud.time);
  EXPECT_EQ(a.image.range, b.image.range);
  EXPECT_EQ(a.image.intensity, b.image.intensity);
}

// Each frame's points made after the capture is closed, two threads at once,
// the last frame first: a frame handed over must hold all it needs.
void expect_pending_frames_as_read(const std::string& pcap, const CaptureOptions& opt, size_t frames) {
  const std::vector<CaptureFrame> read = read_frames(pcap, opt);
  ASSERT_EQ(read.size(), frames);
  std::vector<PendingCaptureFrame> pending;
  const CaptureStats st = read_capture_frames(pcap, opt, [&](PendingCaptureFrame&& f) {
    pending.push_back(std::move(f));
    return true;
  });
  EXPECT_EQ(st.frames_complete, frames);
  ASSERT_EQ(pending.size(), frames);
  std::vector<CaptureFrame> made(frames);
  auto make_every_other = [&](size_t from) {
    for (size_t k = frames - 1 - from; k < frames; k -= 2) made[k] = pending[k].make();
  };
  std::thread a(make_every_other, 0), b(make_every_other, 1);
  a.join(), b.join();
  for (size_t k = 0; k < frames; ++k) {
    SCOPED_TRACE("frame " + std::to_string(k));
    EXPECT_EQ(pending[k].frame_id, read[k].frame_id);
    expect_same_frame(made[k], read[k]);
  }
}

}  // namespace

TEST(CaptureFrames, PointsMadeLaterOnOtherThreadsAreTheFramesReadCaptureGives) {
  Scratch dir;
  for (const auto& [model, name] : {std::pair{VelodyneModel::Hdl64e, "hdl64"}, std::pair{VelodyneModel::Vlp16, "vlp16"}}) {
    SCOPED_TRACE(name);
    VeloSpec v = velo_spec(model, model == VelodyneModel::Vlp16 ? 0x39 : 0x37);
    v.packets *= 3;  // several whole revolutions
    write_bytes(dir / "v.pcap", velodyne_capture(v));
    CaptureOptions opt;
    opt.sensor = name;
    const size_t whole = read_frames(dir / "v.pcap", opt).size();
    ASSERT_GE(whole, 3u);
    expect_pending_frames_as_read(dir / "v.pcap", opt, whole);
  }
  const OusterSpec o(OusterProfile::Single, 16);
  write_bytes(dir / "meta.json", ouster_meta_json(o, MetaLayout::Nested));
  write_bytes(dir / "o.pcap", ouster_capture(o));
  CaptureOptions opt;
  opt.ouster_metadata = dir / "meta.json";
  expect_pending_frames_as_read(dir / "o.pcap", opt, 2);  // frames 8 and 9
}

// ------------------------------------------------------------------ Hesai

namespace {

// Each revolution's points from the generator's rounds and the manual's
// formulas (x right / y forward there; x forward / y left here).
std::vector<std::vector<ExpectedPoint>> expected_hesai(const HesaiSpec& s, Echo echo,
                                                       const HesaiCalibration& cal) {
  const double pi = 3.14159265358979323846;
  const bool dual = s.mode == 0x39;
  const int rounds = hesai_rounds_per_packet(s);
  std::vector<std::vector<ExpectedPoint>> revs(1);
  double prev = -1;
  for (int p = 0; p < s.packets; ++p)
    for (int b = 0; b < 6; ++b) {
      if (dual && (b % 2 == 1) != (echo == Echo::Strongest)) continue;
      const int in_packet = dual ? b / 2 : b, round = p * rounds + in_packet;
      const int A = hesai_azimuth(s, round);
      if (prev >= 0 && A < prev - 18000) revs.emplace_back();
      prev = A;
      const double t_us = hesai_packet_time(s, p) - (rounds - 1 - in_packet) * kHesaiFiringUs;
      for (int ch = 0; ch < 64; ++ch) {
        const uint16_t raw = hesai_raw(round, dual ? b % 2 : 0, ch);
        if (raw == 0) continue;
        int ring = 0;
        for (int o = 0; o < 64; ++o)
          ring += cal.elevation_deg[o] < cal.elevation_deg[ch] || (cal.elevation_deg[o] == cal.elevation_deg[ch] && o < ch);
        const double r = raw * s.unit_mm * 1e-3, w = cal.elevation_deg[ch] * pi / 180;
        const double a = (A / 100.0 + cal.azimuth_offset_deg[ch]) * pi / 180;
        const double x_right = r * std::cos(w) * std::sin(a), y_forward = r * std::cos(w) * std::cos(a);
        revs.back().push_back({y_forward, -x_right, r * std::sin(w), t_us, float(hesai_refl(round, ch)), ring});
      }
    }
  return revs;
}

std::string hesai_capture(const HesaiSpec& s, int skip_packet = -1) {
  return data_capture(s.packets, [&](int p) { return hesai_packet(s, p); }, 1700000000000000000ull, 333000,
                      skip_packet, 10110);
}

HesaiSpec hesai_spec(uint8_t mode) {
  HesaiSpec s;
  s.mode = mode;
  s.packets = (16000 + 36000 + 18000) / s.step / hesai_rounds_per_packet(s);  // 200 deg to 360, a turn, half of one
  return s;
}


}  // namespace

TEST(HesaiCapture, EveryReturnModeDecodesExactly) {
  Scratch dir;
  struct Case {
    uint8_t mode;
    Echo echo;
    bool sequence;
  };
  for (const Case& c : {Case{0x37, Echo::Strongest, false}, Case{0x38, Echo::Strongest, true},
                        Case{0x39, Echo::Strongest, false}, Case{0x39, Echo::Last, true}}) {
    SCOPED_TRACE("mode " + std::to_string(c.mode) + " echo " + std::to_string(int(c.echo)));
    HesaiSpec s = hesai_spec(c.mode);
    s.sequence = c.sequence;
    write_bytes(dir / "h.pcap", hesai_capture(s));
    CaptureOptions opt;
    opt.sensor = "pandar64";
    opt.echo = c.echo;
    CaptureStats st;
    const auto frames = read_frames(dir / "h.pcap", opt, &st);
    ASSERT_EQ(frames.size(), 1u);
    EXPECT_EQ(st.frames_incomplete, 2u);  // the capture starts and ends mid-revolution
    EXPECT_EQ(st.packets_used, size_t(s.packets));
    EXPECT_GT(st.packets_other_port, 0u);
    const auto revs = expected_hesai(s, c.echo, hesai_default_calibration());
    ASSERT_EQ(revs.size(), 3u);
    const CaptureFrame& f = frames[0];
    EXPECT_EQ(f.frame_id, 1u);
    expect_points(f, revs[1]);
    expect_image(f, revs[1], 64, 1800);  // 0.2 deg columns
  }
}

TEST(HesaiCapture, AngleCorrectionFileMovesThePoints) {
  Scratch dir;
  const HesaiSpec s = hesai_spec(0x37);
  write_bytes(dir / "h.pcap", hesai_capture(s));
  HesaiCalibration cal = hesai_default_calibration();
  std::string csv = "Channel,Elevation,Azimuth\r\n";
  for (int ch = 0; ch < 64; ++ch) {
    cal.elevation_deg[ch] += 0.01 * (ch % 5);
    cal.azimuth_offset_deg[ch] = 0.5 - 0.125 * (ch % 9);
    char line[80];
    std::snprintf(line, sizeof line, "%d,%.3f,%.3f\r\n", ch + 1, cal.elevation_deg[ch], cal.azimuth_offset_deg[ch]);
    csv += line;
  }
  write_bytes(dir / "angles.csv", csv);
  CaptureOptions opt;
  opt.sensor = "pandar64";
  opt.sensor_calibration = dir / "angles.csv";
  const auto frames = read_frames(dir / "h.pcap", opt);
  ASSERT_EQ(frames.size(), 1u);
  expect_points(frames[0], expected_hesai(s, Echo::Strongest, cal)[1]);
  opt.image = false;  // clouds only: the same points
  const auto clouds = read_frames(dir / "h.pcap", opt);
  ASSERT_EQ(clouds.size(), 1u);
  EXPECT_EQ(clouds[0].image.size(), 0u);
  EXPECT_EQ(clouds[0].cloud.time, frames[0].cloud.time);
  expect_pending_frames_as_read(dir / "h.pcap", opt, 1);
}

TEST(HesaiCapture, DamagedOrForeignPacketsAreCaught) {
  Scratch dir;
  const HesaiSpec s = hesai_spec(0x37);
  CaptureOptions opt;
  opt.sensor = "pandar64";
  write_bytes(dir / "lost.pcap", hesai_capture(s, s.packets / 2));  // inside the full revolution
  CaptureStats st;
  EXPECT_TRUE(read_frames(dir / "lost.pcap", opt, &st).empty());
  EXPECT_EQ(st.frames_incomplete, 3u);

  // Damaged packets are skipped and counted, not fatal.
  PcapBuilder b;
  for (int p = 0; p < s.packets; ++p) {
    std::string pkt = hesai_packet(s, p);
    if (p == 3) pkt.resize(1000);
    if (p == 4) pkt[1186] = 0x10;  // unknown return mode
    if (p == 5) pkt[0] = 0;        // no start of packet
    if (p == 6) pkt[2] = 40;       // 40 channels: another model
    b.datagram(pkt, 2368, 1);
  }
  write_bytes(dir / "damaged.pcap", b.bytes);
  read_frames(dir / "damaged.pcap", opt, &st);
  EXPECT_EQ(st.packets_skipped, 4u);
  EXPECT_EQ(st.frames_complete, 1u);  // the damage is before the full revolution

  // A Velodyne capture read as a Pandar64, and the reverse: errors naming the file.
  write_bytes(dir / "v.pcap", velodyne_capture(velo_spec(VelodyneModel::Vlp16, 0x37)));
  expect_error([&] { read_frames(dir / "v.pcap", opt); }, dir / "v.pcap",
               "no usable Pandar64 packet among the");
  expect_error([&] { read_frames(dir / "v.pcap", opt); }, dir / "v.pcap", "(one of 1206 bytes was seen)");
  write_bytes(dir / "h.pcap", hesai_capture(s));
  opt.sensor = "vlp16";
  expect_error([&] { read_frames(dir / "h.pcap", opt); }, dir / "h.pcap", "none is a 1206-byte data packet");
  opt.sensor = "pandar40";
  EXPECT_THROW(read_frames(dir / "h.pcap", opt), UsageError);
}

TEST(HesaiCalibration, AngleCorrectionFilesAndTheirErrors) {
  Scratch dir;
  std::string good = "Laser id,Elevation,Azimuth\n";
  for (int ch = 1; ch <= 64; ++ch) good += std::to_string(ch) + "," + std::to_string(15 - ch * 0.6) + ",-1.042\n";
  write_bytes(dir / "good.csv", good);
  const HesaiCalibration c = read_hesai_calibration(dir / "good.csv");
  ASSERT_EQ(c.elevation_deg.size(), 64u);
  EXPECT_NEAR(c.elevation_deg[0], 14.4, 1e-9);
  EXPECT_NEAR(c.azimuth_offset_deg[63], -1.042, 1e-9);
  const HesaiCalibration d = hesai_default_calibration();
  EXPECT_NEAR(d.elevation_deg[0], 14.882, 1e-4);  // channel 1: the top beam
  EXPECT_NEAR(d.elevation_deg[63], -24.897, 1e-4);
  EXPECT_NEAR(d.azimuth_offset_deg[8], 5.208, 1e-9);

  auto bad = [&](const std::string& name, const std::string& text, const std::string& why) {
    write_bytes(dir / name, text);
    expect_error([&] { read_hesai_calibration(dir / name); }, dir / name, why);
  };
  bad("short.csv", good.substr(0, good.rfind("64,")), "needs 64 channels, got 63");
  bad("twice.csv", good + "3,1.0,0.0\n", "channel 3 appears twice");
  bad("far.csv", good.substr(0, good.rfind("64,")) + "65,1.0,0.0\n", "channel 65 is not 1-64");
  bad("words.csv", good.substr(0, good.rfind("64,")) + "64,low,0.0\n", "is not `channel,elevation,azimuth`");
  bad("steep.csv", good.substr(0, good.rfind("64,")) + "64,95,0.0\n", "channel 64: elevation outside [-90, 90]");
  bad("turned.csv", good.substr(0, good.rfind("64,")) + "64,-20,400\n", "azimuth offset outside [-180, 180]");
  expect_error([&] { read_hesai_calibration(dir / "none.csv"); }, dir / "none.csv", "");
}
