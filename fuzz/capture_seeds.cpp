// Writes seed captures for fuzz_capture into DIR (run by run.sh): one
// Ouster frame and a few packets of each Velodyne model, encoded from the
// packet layouts as the tests do, each prefixed with the byte that selects
// the sensor.
#include <fstream>
#include <string>

#include "fuzz/capture_setup.h"
#include "tests/lidar/capture_test_util.h"

using namespace tulip::testing;
using tulip::VelodyneModel;

int main(int argc, char** argv) {
  if (argc != 2) return 2;
  const std::string dir = argv[1];
  OusterSpec s;
  PcapBuilder ouster;
  for (int c0 = 0; c0 < s.W; c0 += s.cpp)
    ouster.datagram(ouster_packet(s, 7, c0, [&](int r, int mid) { return ouster_scene(s.profile, 7, r, mid); }),
                    uint16_t(s.port), ouster_column_time(7, c0, s.W));
  std::ofstream(dir + "/ouster.pcap", std::ios::binary) << '\0' << ouster.bytes;
  // Every Velodyne model, and a VLP-16 in dual-return mode. A whole turn
  // at 1 degree a firing where it fits in the harness's 64 KiB (12 firings
  // a packet); a few packets of the others.
  const VelodyneModel models[4] = {VelodyneModel::Vlp16, VelodyneModel::Vlp32c, VelodyneModel::Hdl32e, VelodyneModel::Hdl64e};
  for (int m = 0; m < 5; ++m) {
    VeloSpec v;
    v.model = models[m % 4];
    if (m == 4) v.mode = 0x39;
    v.packets = 4;
    if (velo_firings_per_packet(v) == 12) v.step = 100, v.start = 0, v.packets = 30;
    PcapBuilder velo;
    for (int p = 0; p < v.packets; ++p) velo.datagram(velodyne_packet(v, p), 2368, uint64_t(p) * 1000000);
    const char select = char(1 | (m % 4) << 1);
    std::ofstream(dir + "/" + tulip::fuzz::kVelodyneSensors[m % 4] + (m == 4 ? "_dual" : "") + ".pcap", std::ios::binary)
        << select << velo.bytes;
  }
  return 0;
}
