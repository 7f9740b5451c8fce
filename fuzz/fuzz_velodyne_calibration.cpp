// Velodyne calibration tables (JSON) through read_capture: the table's
// reader, then the decoder with whatever table it accepts, on a capture of
// the model. Byte 0 picks the model (bits 0-1); the rest is the table.
#include "fuzz/capture_setup.h"
#include "lidar/formats/capture.h"

namespace {

const std::string& capture_path(int model) {
  static std::string paths[4];
  if (paths[model].empty()) {
    const std::string bytes = tulip::fuzz::velodyne_capture(model, false);
    paths[model] = tulip::fuzz::as_file(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size(),
                                        std::string(tulip::fuzz::kVelodyneSensors[model]) + ".pcap");
  }
  return paths[model];
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const int model = data[0] & 3;
  tulip::CaptureOptions opt;
  opt.sensor = tulip::fuzz::kVelodyneSensors[model];
  opt.sensor_calibration = tulip::fuzz::as_file(data + 1, size - 1, "calibration.json");
  return tulip::fuzz::guarded(
      [&] { tulip::read_capture(capture_path(model), opt, [](tulip::CaptureFrame&) { return true; }); });
}
