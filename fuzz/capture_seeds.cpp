// Writes seed captures for fuzz_capture into DIR (run by run.sh): one
// Ouster frame, captures of each Velodyne model (and a dual-return VLP-16)
// and Pandar64 ones (single and dual return), encoded from the packet
// layouts as the tests do, each prefixed with the byte that selects the sensor.
#include <fstream>
#include <string>

#include "fuzz/capture_setup.h"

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
  for (int m = 0; m < 5; ++m) {
    const int model = m % 4;
    const bool dual = m == 4;
    std::ofstream(dir + "/" + tulip::fuzz::kVelodyneSensors[model] + (dual ? "_dual" : "") + ".pcap", std::ios::binary)
        << char(1 | model << 1) << tulip::fuzz::velodyne_capture(model, dual);
  }
  for (bool dual : {false, true})
    std::ofstream(dir + (dual ? "/pandar64_dual.pcap" : "/pandar64.pcap"), std::ios::binary)
        << char(9) << tulip::fuzz::hesai_capture(dual, false);
  return 0;
}
