// `tulip convert CAPTURE.pcap OUT --meta META.json | --sensor MODEL`: the
// complete frames of an Ouster, Velodyne or Hesai capture as range images (.npy,
// .rimg) or clouds (.bin, .pcd, .ply): one frame to a file, or all of them
// to a folder (written whole or not at all).
#pragma once
#include <CLI/CLI.hpp>
#include <filesystem>
#include <string>

#include "lidar/formats/capture.h"  // is_capture_path
#include "lidar/scan_io.h"
#include "util/error.h"  // Interrupted

namespace tulip::cli {

struct CaptureConvertArgs {
  std::string meta, sensor, calibration, echo = "strongest", format = "npy";
  int frame = -1, port = 0;
  bool given() const { return !meta.empty() || !sensor.empty(); }
};

// --meta, --sensor, --return, --calibration, --port: what reading a capture takes.
void add_capture_reader_options(CLI::App& app, CaptureConvertArgs& a);
// Those and convert's --frame and --format.
void add_capture_options(CLI::App& app, CaptureConvertArgs& a);

// A folder output (written whole, through a StagedFolder): `out` without a
// trailing slash.
std::filesystem::path folder_target(const std::string& out);
// What a capture run stopped by SIGINT / SIGTERM reports: its staged frames
// are removed, none reach `target`.
Interrupted capture_stopped(const std::filesystem::path& target);

// The reader's options of a capture input `in` (UsageError for what does not fit).
CaptureOptions capture_options(const CaptureConvertArgs& a, const std::string& in, int cols);

// `wo` for point outputs; `npy_points`: a .npy output holds N x 4 points
// instead of the range image; `image_cols`: a Velodyne or
// Hesai image width (0 = the model's).
int run_convert_capture(const CaptureConvertArgs& a, const std::string& in, const std::string& out,
                        const WriteOptions& wo, bool npy_points, int image_cols);

}  // namespace tulip::cli
