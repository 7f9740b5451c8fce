#include "lidar/formats/capture.h"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <deque>
#include <memory>

#include "lidar/formats/ouster.h"
#include "util/error.h"

namespace tulip {

namespace {

constexpr int kDataPort = 2368;  // Velodyne's and Hesai's default

std::string ports_seen(const std::map<uint16_t, size_t>& ports) {
  if (ports.empty()) return "no UDP packets at all";
  std::string s = "UDP ports seen:";
  for (const auto& [port, n] : ports) s += " " + std::to_string(port) + " (" + std::to_string(n) + ")";
  return s;
}

std::string product_name(int product) {
  char hex[8];
  std::snprintf(hex, sizeof hex, "0x%02x", product & 0xff);
  const char* name = product == 0x21 ? " (HDL-32E)" : product == 0x22 ? " (VLP-16)" : product == 0x28 ? " (VLP-32C)" : "";
  return hex + std::string(name);
}

VelodyneOptions velodyne_options(const CaptureOptions& opt) {
  VelodyneOptions vo;
  vo.model = velodyne_model_from_name(opt.sensor);
  vo.echo = opt.echo;
  vo.image_cols = opt.image_cols;
  vo.image = opt.image;
  if (!opt.sensor_calibration.empty()) vo.calibration = read_velodyne_calibration(opt.sensor_calibration, vo.model);
  return vo;
}

HesaiOptions hesai_options(const CaptureOptions& opt) {
  HesaiOptions ho;
  ho.echo = opt.echo;
  ho.image_cols = opt.image_cols;
  ho.image = opt.image;
  if (!opt.sensor_calibration.empty()) ho.calibration = read_hesai_calibration(opt.sensor_calibration);
  return ho;
}

const CaptureOptions& checked(const std::string& path, const CaptureOptions& opt) {
  if (opt.ouster_metadata.empty() == opt.sensor.empty())
    throw UsageError(path + ": give either the Ouster metadata (a META.json) or the sensor model "
                            "(vlp16, vlp32c, hdl32, hdl64 or pandar64)");
  return opt;
}

}  // namespace

// One decoder (Ouster, Velodyne or Hesai) fed datagrams of its port; its complete
// frames wait in `ready` until next() hands them out.
struct CaptureReader::Impl {
  std::string path;
  CaptureOptions opt;
  std::unique_ptr<PcapReader> pcap;  // opened after the sensor's files are read, as their errors come first
  int port = 0;
  std::unique_ptr<OusterDecoder> ouster;
  std::unique_ptr<VelodyneDecoder> velodyne;
  std::unique_ptr<HesaiDecoder> hesai;
  std::deque<PendingCaptureFrame> ready;
  std::map<uint16_t, size_t> other_ports;  // for messages
  size_t other_port_packets = 0;
  bool ended = false;

  Impl(const std::string& p, const CaptureOptions& o) : path(p), opt(checked(p, o)) {
    if (!opt.ouster_metadata.empty()) open_ouster();
    else if (is_hesai_model(opt.sensor)) open_hesai();
    else open_velodyne();
    pcap = std::make_unique<PcapReader>(path);
  }

  void open_ouster() {
    const OusterMetadata meta = read_ouster_metadata(opt.ouster_metadata);
    port = opt.udp_port > 0 ? opt.udp_port : meta.udp_port_lidar;
    ouster = std::make_unique<OusterDecoder>(meta, [this](OusterScan&& scan) {
      const uint16_t id = scan.frame_id;
      ready.push_back({id, [s = std::move(scan)] {
                         OusterFrame f = make_ouster_frame(s);
                         return CaptureFrame{f.frame_id, f.timestamp_ns, std::move(f.cloud), std::move(f.image)};
                       }});
    });
  }

  // A Velodyne or Hesai decoder on the data port, its revolutions queued
  // with `make_frame` to make their points later.
  template <class Decoder, class Options, class Revolution, class Frame>
  std::unique_ptr<Decoder> spinning_decoder(Options o, Frame (*make_frame)(const Revolution&)) {
    port = opt.udp_port > 0 ? opt.udp_port : kDataPort;
    return std::make_unique<Decoder>(std::move(o), [this, make_frame](Revolution&& rev) {
      const uint64_t index = rev.index;
      ready.push_back({index, [r = std::move(rev), make_frame] {
                         Frame f = make_frame(r);
                         return CaptureFrame{f.index, f.capture_time_ns, std::move(f.cloud), std::move(f.image)};
                       }});
    });
  }

  void open_velodyne() { velodyne = spinning_decoder<VelodyneDecoder>(velodyne_options(opt), make_velodyne_frame); }
  void open_hesai() { hesai = spinning_decoder<HesaiDecoder>(hesai_options(opt), make_hesai_frame); }

  // Datagrams into the decoder until a frame is complete or the file ends.
  void pump() {
    UdpDatagram d;
    while (ready.empty() && !ended) {
      if (!pcap->next(d)) {
        ended = true;
        if (ouster) ouster->finish();
        if (velodyne) velodyne->finish();
        if (hesai) hesai->finish();
        check_packets();
      } else if (d.dst_port != port) {
        ++other_port_packets;
        if (other_ports.size() < 32 || other_ports.count(d.dst_port)) ++other_ports[d.dst_port];
      } else if (ouster) {
        ouster->add_packet(d.payload.data(), d.payload.size());
      } else if (hesai) {
        hesai->add_packet(d.payload.data(), d.payload.size(), d.time_ns);
      } else {
        velodyne->add_packet(d.payload.data(), d.payload.size(), d.time_ns);
      }
    }
  }

  CaptureStats stats() const {
    CaptureStats st;
    st.packets_other_port = other_port_packets;
    st.pcap = pcap->stats();
    if (ouster) {
      const OusterStats& os = ouster->stats();
      st.packets_skipped = os.packets_wrong_size + os.packets_wrong_type;
      st.packets_used = os.packets - st.packets_skipped;
      st.frames_complete = os.frames_complete, st.frames_incomplete = os.frames_incomplete;
      st.columns_invalid = os.columns_invalid;
    } else if (hesai) {
      const HesaiStats& hs = hesai->stats();
      st.packets_skipped = hs.packets_wrong_size + hs.packets_bad_header + hs.packets_bad_mode;
      st.packets_used = hs.packets - st.packets_skipped;
      st.frames_complete = hs.frames_complete, st.frames_incomplete = hs.frames_incomplete;
    } else {
      const VelodyneStats& vs = velodyne->stats();
      st.packets_skipped = vs.packets_wrong_size + vs.packets_wrong_product + vs.packets_bad_mode;
      st.packets_used = vs.packets - st.packets_skipped;
      st.frames_complete = vs.frames_complete, st.frames_incomplete = vs.frames_incomplete;
    }
    return st;
  }

  // At the end of the file: a capture with no packet that fits the sensor is an error.
  void check_packets() const {
    if (ouster) check_ouster_packets();
    else if (hesai) check_hesai_packets();
    else check_velodyne_packets();
  }

  void check_ouster_packets() const {
    const OusterStats& os = ouster->stats();
    const OusterMetadata& meta = ouster->metadata();
    if (os.packets == 0)
      throw file_error(path, "no packets on UDP port " + std::to_string(port) + ", the lidar port of " +
                                 opt.ouster_metadata + " (" + ports_seen(other_ports) + ")");
    if (stats().packets_used == 0)
      throw file_error(path, "none of the " + std::to_string(os.packets) + " packets on port " + std::to_string(port) +
                                 " is a " + std::to_string(ouster_packet_bytes(meta)) + "-byte " +
                                 ouster_profile_name(meta.profile) + " lidar packet as " + opt.ouster_metadata +
                                 " describes (" + std::to_string(meta.pixels_per_column) + " pixels x " +
                                 std::to_string(meta.columns_per_packet) + " columns; a packet of " +
                                 std::to_string(os.last_wrong_size) + " bytes was seen)");
  }

  void check_hesai_packets() const {
    const HesaiStats& hs = hesai->stats();
    if (hs.packets == 0)
      throw file_error(path, "no packets on UDP port " + std::to_string(port) + ", the Pandar64 data port (" +
                                 ports_seen(other_ports) + ")");
    if (stats().packets_used > 0) return;
    const std::string why = hs.packets_wrong_size ? "none is a 1194- or 1198-byte point cloud packet (one of " +
                                                        std::to_string(hs.last_wrong_size) + " bytes was seen)"
                            : hs.packets_bad_header ? "none starts with 0xEEFF for 64 channels x 6 blocks"
                                                    : "none has a known return mode";
    throw file_error(path, "no usable Pandar64 packet among the " + std::to_string(hs.packets) + " on port " +
                               std::to_string(port) + ": " + why);
  }

  void check_velodyne_packets() const {
    const VelodyneStats& vs = velodyne->stats();
    const char* model = velodyne_model_name(velodyne_model_from_name(opt.sensor));
    if (vs.packets == 0)
      throw file_error(path, "no packets on UDP port " + std::to_string(port) + ", the Velodyne data port (" +
                                 ports_seen(other_ports) + ")");
    if (stats().packets_used > 0) return;
    const std::string why = vs.packets_wrong_product
                                ? "they come from product " + product_name(vs.last_product) + ", not a " + model
                            : vs.packets_wrong_size ? "none is a 1206-byte data packet"
                                                    : "none has a known return mode";
    throw file_error(path, "no usable " + std::string(model) + " packet among the " + std::to_string(vs.packets) +
                               " on port " + std::to_string(port) + ": " + why);
  }
};

CaptureReader::CaptureReader(const std::string& pcap_path, const CaptureOptions& opt)
    : impl_(std::make_unique<Impl>(pcap_path, opt)) {}

CaptureReader::~CaptureReader() = default;

std::optional<PendingCaptureFrame> CaptureReader::next() {
  impl_->pump();
  if (impl_->ready.empty()) return std::nullopt;
  PendingCaptureFrame f = std::move(impl_->ready.front());
  impl_->ready.pop_front();
  return f;
}

CaptureStats CaptureReader::stats() const { return impl_->stats(); }

bool is_capture_path(const std::string& path) {
  std::string lower = path;
  std::transform(lower.begin(), lower.end(), lower.begin(), [](unsigned char ch) { return char(std::tolower(ch)); });
  auto ends = [&](const std::string& ext) {
    return lower.size() >= ext.size() && lower.compare(lower.size() - ext.size(), ext.size(), ext) == 0;
  };
  return ends(".pcap") || ends(".pcapng");
}

CaptureStats read_capture_frames(const std::string& pcap_path, const CaptureOptions& opt,
                                 const std::function<bool(PendingCaptureFrame&&)>& on_frame) {
  CaptureReader reader(pcap_path, opt);
  while (std::optional<PendingCaptureFrame> f = reader.next())
    if (!on_frame(std::move(*f))) {
      CaptureStats st = reader.stats();
      st.stopped_early = true;
      return st;
    }
  return reader.stats();
}

CaptureStats read_capture(const std::string& pcap_path, const CaptureOptions& opt,
                          const std::function<bool(CaptureFrame&)>& on_frame) {
  return read_capture_frames(pcap_path, opt, [&](PendingCaptureFrame&& p) {
    CaptureFrame f = p.make();
    return on_frame(f);
  });
}

}  // namespace tulip
