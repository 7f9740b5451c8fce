#include "lidar/formats/pcap.h"

#include <pcap/pcap.h>
#include <sys/stat.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>

#include "util/bytes.h"
#include "util/error.h"

namespace tulip {

namespace {

uint16_t be16(const uint8_t* p) { return uint16_t(p[0] << 8 | p[1]); }
uint32_t be32(const uint8_t* p) { return uint32_t(p[0]) << 24 | uint32_t(p[1]) << 16 | uint32_t(p[2]) << 8 | p[3]; }

constexpr uint16_t kEtherIpv4 = 0x0800;
constexpr uint8_t kProtoUdp = 17;
constexpr size_t kMaxIpPayload = 65535 - 20;  // total length is 16 bits, header >= 20 bytes
constexpr int kLinkLoopNetworkOrder = 108;    // DLT_LOOP on Linux
constexpr int kLinkSll = 113, kLinkSll2 = 276, kLinkIpv4 = 228, kLinkRawFile = 101;

bool is_vlan(uint16_t type) { return type == 0x8100 || type == 0x88a8 || type == 0x9100; }

bool supported_link(int dlt) {
  return dlt == DLT_EN10MB || dlt == kLinkSll || dlt == kLinkSll2 || dlt == DLT_RAW || dlt == kLinkRawFile ||
         dlt == kLinkIpv4 || dlt == DLT_NULL || dlt == kLinkLoopNetworkOrder;
}

}  // namespace

// One datagram being rebuilt: its bytes so far and which 8-byte units arrived.
struct PcapReader::Pending {
  std::vector<uint8_t> data;
  std::vector<bool> have;
  size_t units_have = 0;
  size_t total = 0;
  bool total_known = false;
  uint64_t time_ns = 0;
  size_t first_record = 0;
};

PcapReader::PcapReader(const std::string& path) : path_(path) {
  // libpcap reads through stdio, whose own buffer is a disk block: a read
  // call per 4 KiB was most of the time spent splitting a capture into
  // frames. glibc takes a larger size only with a buffer given: up to 1 MiB,
  // a smaller file's size (plus the byte that finds its end).
  FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) throw file_error(path, std::string("cannot open: ") + std::strerror(errno));
  size_t size = size_t(1) << 20;
  struct stat st {};
  if (::fstat(::fileno(f), &st) == 0 && S_ISREG(st.st_mode)) size = std::min(size, size_t(st.st_size) + 1);
  buffer_.reset(new char[size]);
  std::setvbuf(f, buffer_.get(), _IOFBF, size);
  char err[PCAP_ERRBUF_SIZE] = {0};
  pcap_t* p = pcap_fopen_offline_with_tstamp_precision(f, PCAP_TSTAMP_PRECISION_NANO, err);
  if (!p) {
    std::fclose(f);  // pcap_close closes it once libpcap has taken it
    throw file_error(path, std::string("cannot read as a pcap/pcapng capture: ") + err);
  }
  handle_ = p;
  link_type_ = pcap_datalink(p);
  if (!supported_link(link_type_)) {
    pcap_close(p);
    handle_ = nullptr;
    throw file_error(path, "unsupported link type " + std::to_string(link_type_) +
                               " (expected Ethernet, Linux cooked, raw IP or loopback)");
  }
}

PcapReader::~PcapReader() {
  if (handle_) pcap_close(static_cast<pcap_t*>(handle_));
}

bool PcapReader::read_record(const uint8_t*& data, size_t& size, uint64_t& time_ns) {
  pcap_pkthdr* hdr = nullptr;
  const u_char* bytes = nullptr;
  const int rc = pcap_next_ex(static_cast<pcap_t*>(handle_), &hdr, &bytes);
  if (rc == PCAP_ERROR_BREAK) return false;  // end of file
  if (rc != 1)
    throw file_error(path_, "truncated or corrupt capture after record " + std::to_string(stats_.records) + ": " +
                                pcap_geterr(static_cast<pcap_t*>(handle_)));
  ++stats_.records;
  data = bytes;
  size = hdr->caplen;
  // The reader was opened with nanosecond precision: tv_usec holds nanoseconds.
  const int64_t sec = std::max<int64_t>(0, int64_t(hdr->ts.tv_sec));
  time_ns = uint64_t(sec) * 1000000000ull + uint64_t(std::max<int64_t>(0, int64_t(hdr->ts.tv_usec)));
  return true;
}

// Finds the IPv4 header behind the link layer; false (counted) if there is none.
bool PcapReader::network_layer(const uint8_t* d, size_t n, const uint8_t*& ip, size_t& ip_size) {
  PcapStats& st = stats_;
  size_t off = 0;
  uint16_t type = kEtherIpv4;
  if (link_type_ == DLT_EN10MB) {
    if (n < 14) return ++st.malformed, false;
    type = be16(d + 12);
    off = 14;
    for (int tags = 0; is_vlan(type) && tags < 2; ++tags, off += 4) {
      if (n < off + 4) return ++st.malformed, false;
      type = be16(d + off + 2);
    }
  } else if (link_type_ == kLinkSll) {
    if (n < 16) return ++st.malformed, false;
    type = be16(d + 14), off = 16;
  } else if (link_type_ == kLinkSll2) {
    if (n < 20) return ++st.malformed, false;
    type = be16(d), off = 20;
  } else if (link_type_ == DLT_NULL || link_type_ == kLinkLoopNetworkOrder) {
    if (n < 4) return ++st.malformed, false;
    uint32_t family;
    std::memcpy(&family, d, 4);
    // AF_INET is 2 everywhere; the word is in the capturing host's byte order.
    if (family != 2u && family != 0x02000000u) type = 0;
    off = 4;
  }
  if (type != kEtherIpv4 || n <= off || (d[off] >> 4) != 4) return ++st.not_udp, false;
  ip = d + off;
  ip_size = n - off;
  return true;
}

bool PcapReader::next(UdpDatagram& out) {
  const uint8_t* data = nullptr;
  size_t size = 0;
  uint64_t time_ns = 0;
  while (read_record(data, size, time_ns)) {
    expire_fragments();
    const uint8_t* ip = nullptr;
    size_t ip_size = 0;
    if (!network_layer(data, size, ip, ip_size)) continue;
    if (handle_ipv4(ip, ip_size, time_ns, out)) return true;
  }
  stats_.fragments_dropped += pending_.size();  // never completed
  pending_.clear();
  return false;
}

bool PcapReader::handle_ipv4(const uint8_t* ip, size_t size, uint64_t time_ns, UdpDatagram& out) {
  if (size < 20) return ++stats_.malformed, false;
  const size_t ihl = size_t(ip[0] & 0x0f) * 4;
  const size_t total = be16(ip + 2);
  // A total length beyond the captured bytes is a cut-off packet; below it, link padding.
  if (ihl < 20 || total < ihl || total > size) return ++stats_.malformed, false;
  const uint16_t frag = be16(ip + 6);
  const bool more = frag & 0x2000;
  const size_t offset = size_t(frag & 0x1fff) * 8;
  const uint8_t proto = ip[9];
  if (proto != kProtoUdp) return ++stats_.not_udp, false;
  const uint32_t src = be32(ip + 12), dst = be32(ip + 16);
  if (more || offset > 0)
    return handle_fragment(Key{src, dst, be16(ip + 4), proto}, ip + ihl, total - ihl, offset, more, time_ns, out);
  return udp_to(ip + ihl, total - ihl, src, dst, time_ns, out);
}

bool PcapReader::handle_fragment(const Key& key, const uint8_t* data, size_t size, size_t offset, bool more,
                                 uint64_t time_ns, UdpDatagram& out) {
  ++stats_.fragments;
  auto it = pending_.find(key);
  auto drop = [&] {
    ++stats_.fragments_dropped;
    if (it != pending_.end()) pending_.erase(it);
    return false;
  };
  // Only the last fragment may end off an 8-byte boundary; nothing may pass 64 KiB.
  if ((more && (size % 8 != 0 || size == 0)) || offset + size > kMaxIpPayload) return drop();
  if (it == pending_.end()) {
    if (pending_.size() >= kMaxPendingDatagrams) {
      auto oldest = std::min_element(pending_.begin(), pending_.end(), [](const auto& a, const auto& b) {
        return a.second->first_record < b.second->first_record;
      });
      pending_.erase(oldest);
      ++stats_.fragments_dropped;
    }
    auto p = std::make_unique<Pending>();
    p->time_ns = time_ns;
    p->first_record = stats_.records;
    it = pending_.emplace(key, std::move(p)).first;
  }
  Pending& p = *it->second;
  const size_t end = offset + size;
  if (p.total_known && end > p.total) return drop();
  if (!more) {
    if ((p.total_known && p.total != end) || p.data.size() > end) return drop();
    p.total = end, p.total_known = true;
  }
  if (p.data.size() < end) p.data.resize(end);
  std::copy(data, data + size, p.data.begin() + long(offset));
  const size_t units_end = (end + 7) / 8;
  if (p.have.size() < units_end) p.have.resize(units_end, false);
  for (size_t u = offset / 8; u < units_end; ++u)
    if (!p.have[u]) p.have[u] = true, ++p.units_have;
  if (!p.total_known || p.units_have != (p.total + 7) / 8) return false;
  ++stats_.reassembled;
  const std::vector<uint8_t> whole = std::move(p.data);
  const uint64_t first_time = p.time_ns;
  pending_.erase(it);
  return udp_to(whole.data(), whole.size(), std::get<0>(key), std::get<1>(key), first_time, out);
}

bool PcapReader::udp_to(const uint8_t* udp, size_t size, uint32_t src, uint32_t dst, uint64_t time_ns,
                        UdpDatagram& out) {
  if (size < 8) return ++stats_.malformed, false;
  const size_t len = be16(udp + 4);
  if (len < 8 || len > size) return ++stats_.malformed, false;
  out.src_ip = src, out.dst_ip = dst;
  out.src_port = be16(udp), out.dst_port = be16(udp + 2);
  out.time_ns = time_ns;
  out.payload.assign(udp + 8, udp + len);
  ++stats_.datagrams;
  return true;
}

void PcapReader::expire_fragments() {
  for (auto it = pending_.begin(); it != pending_.end();) {
    if (stats_.records - it->second->first_record > kFragmentWindow) {
      it = pending_.erase(it);
      ++stats_.fragments_dropped;
    } else {
      ++it;
    }
  }
}

std::string pcap_file_header(uint32_t link_type, uint32_t snaplen) {
  std::string h(24, '\0');
  put_le(h, 0, 0xa1b2c3d4, 4), put_le(h, 4, 2, 2), put_le(h, 6, 4, 2);  // magic, version 2.4
  put_le(h, 16, snaplen, 4), put_le(h, 20, link_type, 4);
  return h;
}

std::string pcap_record(const std::string& frame, uint64_t time_ns, size_t caplen) {
  const size_t kept = std::min(caplen, frame.size());
  std::string r(16, '\0');
  put_le(r, 0, time_ns / 1000000000, 4), put_le(r, 4, (time_ns / 1000) % 1000000, 4);
  put_le(r, 8, kept, 4), put_le(r, 12, frame.size(), 4);
  return r.append(frame, 0, kept);
}

std::string ethernet_header(bool vlan) {
  std::string h("\x01\x02\x03\x04\x05\x06\x0a\x0b\x0c\x0d\x0e\x0f", 12);  // destination, source
  if (vlan) h.append("\x81\x00\x00\x05", 4);
  return h.append("\x08\x00", 2);  // IPv4
}

std::string linux_sll_header() {
  std::string h(16, '\0');
  put_be(h, 2, 1, 2), put_be(h, 4, 6, 2), put_be(h, 14, 0x0800, 2);  // ARPHRD_ETHER, 6-byte address, IPv4
  return h;
}

std::string ipv4_packet(const std::string& payload, uint16_t id, bool more_fragments, size_t offset, uint8_t protocol) {
  std::string h(20, '\0');
  h[0] = 0x45;  // version 4, 5 words
  put_be(h, 2, 20 + payload.size(), 2), put_be(h, 4, id, 2);
  put_be(h, 6, (more_fragments ? 0x2000 : 0) | (offset / 8), 2);
  h[8] = 64, h[9] = char(protocol);
  put_be(h, 12, 0xc0a80164, 4), put_be(h, 16, 0xc0a80101, 4);
  return h + payload;
}

std::string udp_datagram(const std::string& payload, uint16_t dst_port, uint16_t src_port) {
  std::string h(8, '\0');
  put_be(h, 0, src_port, 2), put_be(h, 2, dst_port, 2), put_be(h, 4, 8 + payload.size(), 2);
  return h + payload;
}

}  // namespace tulip
