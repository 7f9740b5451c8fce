// pcap captures through read_capture: the pcap container, IPv4 reassembly
// and the packet decoders. Byte 0 picks the sensor: even = Ouster, odd with
// bit 3 = the Pandar64, else odd = a Velodyne model from its bits 1-2 (the
// models lay out blocks differently).
#include "fuzz/capture_setup.h"
#include "lidar/formats/capture.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  tulip::CaptureOptions opt;
  if ((data[0] & 9) == 9) opt.sensor = "pandar64";
  else if (data[0] & 1) opt.sensor = tulip::fuzz::kVelodyneSensors[(data[0] >> 1) & 3];
  else opt.ouster_metadata = tulip::fuzz::ouster_metadata_path();
  const std::string path = tulip::fuzz::as_file(data + 1, size - 1, "capture.pcap");
  return tulip::fuzz::guarded([&] { tulip::read_capture(path, opt, [](tulip::CaptureFrame&) { return true; }); });
}
