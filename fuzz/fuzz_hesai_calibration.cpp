// Hesai angle-correction files (CSV) through read_capture: the file's
// reader, then the Pandar64 decoder with whatever angles it accepts, on a
// whole turn (its points made).
#include "fuzz/capture_setup.h"
#include "lidar/formats/capture.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string capture = [] {
    const std::string bytes = tulip::fuzz::hesai_capture(false, true);
    return tulip::fuzz::as_file(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size(), "pandar64.pcap");
  }();
  tulip::CaptureOptions opt;
  opt.sensor = "pandar64";
  opt.sensor_calibration = tulip::fuzz::as_file(data, size, "angles.csv");
  return tulip::fuzz::guarded([&] { tulip::read_capture(capture, opt, [](tulip::CaptureFrame&) { return true; }); });
}
