// Writes seed captures for fuzz_capture into DIR (run by run.sh): one
// Ouster frame and a few VLP-16 packets, encoded from the packet layouts as
// the tests do, each prefixed with the byte that selects the sensor.
#include <fstream>
#include <string>

#include "tests/lidar/capture_test_util.h"

using namespace tulip::testing;

int main(int argc, char** argv) {
  if (argc != 2) return 2;
  const std::string dir = argv[1];
  OusterSpec s;
  PcapBuilder ouster;
  for (int c0 = 0; c0 < s.W; c0 += s.cpp)
    ouster.datagram(ouster_packet(s, 7, c0, [&](int r, int mid) { return ouster_scene(s.profile, 7, r, mid); }),
                    uint16_t(s.port), ouster_column_time(7, c0, s.W));
  std::ofstream(dir + "/ouster.pcap", std::ios::binary) << '\0' << ouster.bytes;
  VeloSpec v;
  v.packets = 4;
  PcapBuilder velo;
  for (int p = 0; p < v.packets; ++p) velo.datagram(velodyne_packet(v, p), 2368, uint64_t(p) * 1000000);
  std::ofstream(dir + "/vlp16.pcap", std::ios::binary) << '\1' << velo.bytes;
  return 0;
}
