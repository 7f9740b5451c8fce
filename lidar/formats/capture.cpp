#include "lidar/formats/capture.h"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <memory>

#include "lidar/formats/ouster.h"
#include "util/error.h"

namespace tulip {

namespace {

constexpr int kVelodyneDataPort = 2368;

std::string ports_seen(const std::map<uint16_t, size_t>& ports) {
  if (ports.empty()) return "no UDP packets at all";
  std::string s = "UDP ports seen:";
  for (const auto& [port, n] : ports) s += " " + std::to_string(port) + " (" + std::to_string(n) + ")";
  return s;
}

// Streams the datagrams of `path` on `port` into a decoder (`add`), then
// flushes it (`finish`) unless on_frame asked to stop. Returns the other
// ports seen, for messages.
std::map<uint16_t, size_t> stream(const std::string& path, int port, CaptureStats& st, const bool& stop,
                                  const std::function<void(const UdpDatagram&)>& add,
                                  const std::function<void()>& finish) {
  PcapReader pcap(path);
  std::map<uint16_t, size_t> other_ports;
  UdpDatagram d;
  while (!stop && pcap.next(d)) {
    if (d.dst_port != port) {
      ++st.packets_other_port;
      if (other_ports.size() < 32 || other_ports.count(d.dst_port)) ++other_ports[d.dst_port];
      continue;
    }
    add(d);
  }
  st.stopped_early = stop;
  st.pcap = pcap.stats();
  if (!stop) finish();
  return other_ports;
}

using OnFrame = std::function<bool(PendingCaptureFrame&&)>;

// Hands a frame on until on_frame says stop.
void emit(bool& stop, const OnFrame& on_frame, PendingCaptureFrame&& f) {
  if (!stop) stop = !on_frame(std::move(f));
}

CaptureStats read_ouster(const std::string& path, const CaptureOptions& opt, const OnFrame& on_frame) {
  const OusterMetadata meta = read_ouster_metadata(opt.ouster_metadata);
  const int port = opt.udp_port > 0 ? opt.udp_port : meta.udp_port_lidar;
  CaptureStats st;
  bool stop = false;
  OusterDecoder dec(meta, [&](OusterScan&& scan) {
    const uint16_t id = scan.frame_id;
    emit(stop, on_frame, {id, [s = std::move(scan)] {
                            OusterFrame f = make_ouster_frame(s);
                            return CaptureFrame{f.frame_id, f.timestamp_ns, std::move(f.cloud), std::move(f.image)};
                          }});
  });
  const auto other = stream(
      path, port, st, stop, [&](const UdpDatagram& d) { dec.add_packet(d.payload.data(), d.payload.size()); },
      [&] { dec.finish(); });
  const OusterStats& os = dec.stats();
  if (os.packets == 0)
    throw file_error(path, "no packets on UDP port " + std::to_string(port) + ", the lidar port of " +
                               opt.ouster_metadata + " (" + ports_seen(other) + ")");
  st.packets_skipped = os.packets_wrong_size + os.packets_wrong_type;
  st.packets_used = os.packets - st.packets_skipped;
  if (st.packets_used == 0)
    throw file_error(path, "none of the " + std::to_string(os.packets) + " packets on port " + std::to_string(port) +
                               " is a " + std::to_string(ouster_packet_bytes(meta)) + "-byte " +
                               ouster_profile_name(meta.profile) + " lidar packet as " + opt.ouster_metadata +
                               " describes (" + std::to_string(meta.pixels_per_column) + " pixels x " +
                               std::to_string(meta.columns_per_packet) + " columns; a packet of " +
                               std::to_string(os.last_wrong_size) + " bytes was seen)");
  st.frames_complete = os.frames_complete, st.frames_incomplete = os.frames_incomplete;
  st.columns_invalid = os.columns_invalid;
  return st;
}

std::string product_name(int product) {
  char hex[8];
  std::snprintf(hex, sizeof hex, "0x%02x", product & 0xff);
  const char* name = product == 0x21 ? " (HDL-32E)" : product == 0x22 ? " (VLP-16)" : product == 0x28 ? " (VLP-32C)" : "";
  return hex + std::string(name);
}

CaptureStats read_velodyne(const std::string& path, const CaptureOptions& opt, const OnFrame& on_frame) {
  VelodyneOptions vo;
  vo.model = velodyne_model_from_name(opt.velodyne_sensor);
  vo.echo = opt.echo;
  vo.image_cols = opt.image_cols;
  vo.image = opt.image;
  if (!opt.velodyne_calibration.empty()) vo.calibration = read_velodyne_calibration(opt.velodyne_calibration, vo.model);
  const int port = opt.udp_port > 0 ? opt.udp_port : kVelodyneDataPort;
  CaptureStats st;
  bool stop = false;
  VelodyneDecoder dec(vo, [&](VelodyneRevolution&& rev) {
    const uint64_t index = rev.index;
    emit(stop, on_frame, {index, [r = std::move(rev)] {
                            VelodyneFrame f = make_velodyne_frame(r);
                            return CaptureFrame{f.index, f.capture_time_ns, std::move(f.cloud), std::move(f.image)};
                          }});
  });
  const auto other = stream(
      path, port, st, stop,
      [&](const UdpDatagram& d) { dec.add_packet(d.payload.data(), d.payload.size(), d.time_ns); },
      [&] { dec.finish(); });
  const VelodyneStats& vs = dec.stats();
  if (vs.packets == 0)
    throw file_error(path, "no packets on UDP port " + std::to_string(port) + ", the Velodyne data port (" +
                               ports_seen(other) + ")");
  st.packets_skipped = vs.packets_wrong_size + vs.packets_wrong_product + vs.packets_bad_mode;
  st.packets_used = vs.packets - st.packets_skipped;
  if (st.packets_used == 0) {
    std::string why = vs.packets_wrong_product
                          ? "they come from product " + product_name(vs.last_product) + ", not a " +
                                velodyne_model_name(vo.model)
                          : vs.packets_wrong_size ? "none is a 1206-byte data packet" : "none has a known return mode";
    throw file_error(path, "no usable " + std::string(velodyne_model_name(vo.model)) + " packet among the " +
                               std::to_string(vs.packets) + " on port " + std::to_string(port) + ": " + why);
  }
  st.frames_complete = vs.frames_complete, st.frames_incomplete = vs.frames_incomplete;
  return st;
}

}  // namespace

bool is_capture_path(const std::string& path) {
  std::string lower = path;
  std::transform(lower.begin(), lower.end(), lower.begin(), [](unsigned char ch) { return char(std::tolower(ch)); });
  auto ends = [&](const std::string& ext) {
    return lower.size() >= ext.size() && lower.compare(lower.size() - ext.size(), ext.size(), ext) == 0;
  };
  return ends(".pcap") || ends(".pcapng");
}

CaptureStats read_capture_frames(const std::string& pcap_path, const CaptureOptions& opt, const OnFrame& on_frame) {
  const bool ouster = !opt.ouster_metadata.empty(), velodyne = !opt.velodyne_sensor.empty();
  if (ouster == velodyne)
    throw UsageError(pcap_path + ": give either the Ouster metadata (a META.json) or the Velodyne model "
                                 "(vlp16, vlp32c, hdl32 or hdl64)");
  return ouster ? read_ouster(pcap_path, opt, on_frame) : read_velodyne(pcap_path, opt, on_frame);
}

CaptureStats read_capture(const std::string& pcap_path, const CaptureOptions& opt,
                          const std::function<bool(CaptureFrame&)>& on_frame) {
  return read_capture_frames(pcap_path, opt, [&](PendingCaptureFrame&& p) {
    CaptureFrame f = p.make();
    return on_frame(f);
  });
}

}  // namespace tulip
