// UDP datagrams out of a pcap / pcapng capture (libpcap): Ethernet (VLAN
// tags too), Linux cooked (SLL, SLL2), raw IP and BSD loopback links, IPv4
// with fragments reassembled. Anything else in the file is counted and skipped.
// And the pieces to write one (simulated sensors, benchmarks, tests).
#pragma once
#include <cstddef>
#include <cstdint>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <tuple>
#include <vector>

namespace tulip {

struct UdpDatagram {
  uint32_t src_ip = 0, dst_ip = 0;  // host byte order
  uint16_t src_port = 0, dst_port = 0;
  uint64_t time_ns = 0;             // capture time, ns since the epoch (first fragment's)
  std::vector<uint8_t> payload;
};

struct PcapStats {
  size_t records = 0;             // records read from the file
  size_t datagrams = 0;           // UDP datagrams handed out
  size_t not_udp = 0;             // other link / network / transport protocols
  size_t malformed = 0;           // bad or cut-off Ethernet / IPv4 / UDP headers
  size_t fragments = 0;           // IPv4 fragments seen
  size_t reassembled = 0;         // datagrams rebuilt from fragments
  size_t fragments_dropped = 0;   // datagrams whose fragments were bad, evicted or never completed
};

// Bounds on reassembly memory: at most this many datagrams in flight (the
// oldest is dropped beyond it), each dropped if not complete within
// kFragmentWindow records of its first fragment.
constexpr size_t kMaxPendingDatagrams = 64;
constexpr size_t kFragmentWindow = 4096;

// Reads one capture file front to back, a datagram at a time (never the
// whole file). Every problem with the file itself (unreadable, not a
// capture, truncated record, unsupported link type) throws
// file_error(path, ...); bad packets inside a good file are only counted.
class PcapReader {
 public:
  explicit PcapReader(const std::string& path);
  ~PcapReader();
  PcapReader(const PcapReader&) = delete;
  PcapReader& operator=(const PcapReader&) = delete;

  // The next UDP datagram; false at the end of the file.
  bool next(UdpDatagram& out);
  const PcapStats& stats() const { return stats_; }
  const std::string& path() const { return path_; }

 private:
  struct Pending;
  using Key = std::tuple<uint32_t, uint32_t, uint16_t, uint8_t>;  // src, dst, id, protocol

  bool read_record(const uint8_t*& data, size_t& size, uint64_t& time_ns);
  bool network_layer(const uint8_t* data, size_t size, const uint8_t*& ip, size_t& ip_size);
  bool handle_ipv4(const uint8_t* ip, size_t size, uint64_t time_ns, UdpDatagram& out);
  bool handle_fragment(const Key& key, const uint8_t* data, size_t size, size_t offset, bool more, uint64_t time_ns,
                       UdpDatagram& out);
  bool udp_to(const uint8_t* udp, size_t size, uint32_t src, uint32_t dst, uint64_t time_ns, UdpDatagram& out);
  void expire_fragments();

  std::string path_;
  std::unique_ptr<char[]> buffer_;  // the stdio buffer libpcap reads through; outlives handle_ (closed first)
  void* handle_ = nullptr;          // pcap_t*, kept out of this header
  int link_type_ = 0;
  PcapStats stats_;
  std::map<Key, std::unique_ptr<Pending>> pending_;
};

// ------------------------------------------------------------ writing
// pcap 2.4 with microsecond stamps, little-endian; headers without checksums
// (readers, ours and libpcap's, do not check them).

constexpr uint32_t kLinkEthernet = 1, kLinkLinuxSll = 113;

std::string pcap_file_header(uint32_t link_type = kLinkEthernet, uint32_t snaplen = 65535);
// A record: its header (stamp, captured and original length) and the first
// `caplen` bytes of `frame` (all of it by default).
std::string pcap_record(const std::string& frame, uint64_t time_ns,
                        size_t caplen = std::numeric_limits<size_t>::max());
// Link headers for IPv4: Ethernet (with an 802.1Q tag if `vlan`) or Linux cooked (SLL).
std::string ethernet_header(bool vlan = false);
std::string linux_sll_header();
// An IPv4 packet of 20 header bytes around `payload` (192.168.1.100 -> 192.168.1.1);
// `offset` in bytes, a multiple of 8, for fragments.
std::string ipv4_packet(const std::string& payload, uint16_t id, bool more_fragments = false, size_t offset = 0,
                        uint8_t protocol = 17);
std::string udp_datagram(const std::string& payload, uint16_t dst_port, uint16_t src_port = 7000);

}  // namespace tulip
