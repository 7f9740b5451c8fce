#include "apps/tulip/convert_capture.h"

#include <cstdio>
#include <filesystem>
#include <iostream>

#include "lidar/formats/capture.h"
#include "lidar/formats/spinning.h"
#include "util/error.h"
#include "util/stop_signal.h"

namespace tulip::cli {
namespace convert_capture_impl {  // named per file: the CLI is a unity build

namespace fs = std::filesystem;

// A folder target: an existing folder, a trailing slash, or no extension.
bool is_folder_target(const std::string& out) {
  std::error_code ec;
  return out.back() == '/' || fs::is_directory(out, ec) || fs::path(out).extension().empty();
}

// What the output format takes, checked before any work.
void check_output(const std::string& path, const WriteOptions& wo) {
  const ScanFormat f = format_from_extension(path);
  if (f == ScanFormat::Unknown) throw UsageError(path + ": unknown output format (expected .bin, .pcd, .ply, .npy or .rimg)");
  if (wo.compress && f != ScanFormat::Pcd) throw UsageError("--compress applies to .pcd output, not " + path);
  if (!wo.bin_fields.empty() && f != ScanFormat::Bin) throw UsageError("--fields applies to .bin output, not " + path);
  if (f == ScanFormat::Bin) bin_layout(path, wo.bin_fields);  // UsageError on a bad layout
}

bool writes_image(const std::string& path, bool npy_points) {
  const ScanFormat f = format_from_extension(path);
  return f == ScanFormat::Rimg || (f == ScanFormat::Npy && !npy_points);
}

void write_frame(const std::string& path, const CaptureFrame& f, const WriteOptions& wo, bool npy_points) {
  if (writes_image(path, npy_points))
    write_range_image(path, f.image, wo.durability);
  else
    write_scan(path, f.cloud, wo);
}

std::string stats_words(const CaptureStats& st) {
  return std::string(st.stopped_early ? "up to that frame: " : "") + "frames " + std::to_string(st.frames_complete) +
         " complete, " + std::to_string(st.frames_incomplete) + " incomplete dropped; lidar packets " +
         std::to_string(st.packets_used) + " used, " + std::to_string(st.packets_skipped) + " skipped; " +
         std::to_string(st.pcap.fragments_dropped) + " IP datagrams lost to bad fragments";
}

std::string no_frame(const CaptureStats& st) {
  return "has no complete frame (" + std::to_string(st.frames_incomplete) + " incomplete dropped)";
}

int to_file(const CaptureConvertArgs& a, const CaptureOptions& opt, const std::string& in, const std::string& out,
            const WriteOptions& wo, bool npy_points) {
  check_output(out, wo);
  const int want = a.frame < 0 ? 0 : a.frame;
  int seen = 0;
  CaptureFrame got;
  bool found = false;
  const CaptureStats st = read_capture(in, opt, [&](CaptureFrame& f) {
    if (seen++ < want) return true;
    got = std::move(f);
    found = true;
    return false;
  });
  if (!found)
    throw file_error(in, seen == 0 ? no_frame(st)
                                   : "has " + std::to_string(seen) + " complete frames; --frame " +
                                         std::to_string(want) + " asks for one more than that (0 = the first)");
  write_frame(out, got, wo, npy_points);
  std::cout << in << " -> " << out << ": frame " << want << " (sensor frame " << got.frame_id << "), "
            << (writes_image(out, npy_points) ? std::to_string(got.image.rows) + "x" + std::to_string(got.image.cols) + " range image"
                                              : std::to_string(got.cloud.size()) + " points")
            << "; " << stats_words(st) << "\n";
  return 0;
}

// Every frame goes to a hidden folder beside `out` first, so a capture that
// turns out damaged halfway, or a run stopped by SIGINT / SIGTERM, leaves
// nothing behind.
int to_folder(const CaptureConvertArgs& a, const CaptureOptions& opt, const std::string& in, const std::string& out,
              const WriteOptions& wo, bool npy_points) {
  if (a.frame >= 0) throw UsageError("--frame picks one frame for a file output; " + out + " is a folder");
  const std::string ext = "." + a.format;
  check_output("x" + ext, wo);
  StagedFolder staged(folder_target(out), StagedFolder::Reveal::AtPublish);
  WriteOptions deferred = wo;
  deferred.durability = Durability::Deferred;
  size_t n = 0;
  uint64_t first_id = 0, last_id = 0;
  install_stop_handlers();
  const CaptureStats st = read_capture(in, opt, [&](CaptureFrame& f) {
    if (stop_requested()) throw capture_stopped(staged.target());
    char name[32];
    std::snprintf(name, sizeof name, "%06zu", n);
    write_frame(staged.file(name + ext), f, deferred, npy_points);
    staged.commit_if_due();
    if (n++ == 0) first_id = f.frame_id;
    last_id = f.frame_id;
    return true;
  });
  if (stop_requested()) throw capture_stopped(staged.target());
  if (n == 0) throw file_error(in, no_frame(st));
  staged.publish();
  char last[32];
  std::snprintf(last, sizeof last, "%06zu", n - 1);
  std::cout << in << " -> " << staged.target().string() << "/: " << n << " frames, 000000" << ext << " to " << last
            << ext << " (sensor frames " << first_id << " to " << last_id << "); " << stats_words(st) << "\n";
  return 0;
}

}  // namespace convert_capture_impl

Interrupted capture_stopped(const std::filesystem::path& target) {
  return Interrupted("nothing written to " + target.string() + " (a capture's frames appear all together)");
}

std::filesystem::path folder_target(const std::string& out) {
  std::filesystem::path target(out);
  return target.has_filename() ? target : target.parent_path();
}

CaptureOptions capture_options(const CaptureConvertArgs& a, const std::string& in, int cols) {
  if (!is_capture_path(in))
    throw UsageError("--meta / --sensor apply to .pcap / .pcapng captures, not " + in);
  CaptureOptions o;
  o.echo = echo_from_name(a.echo, "--return");
  if (!a.calibration.empty() && a.sensor.empty()) throw UsageError("--calibration is for Velodyne and Hesai captures (--sensor)");
  o.ouster_metadata = a.meta, o.sensor = a.sensor, o.sensor_calibration = a.calibration;
  o.image_cols = cols, o.udp_port = a.port;
  return o;
}

void add_capture_reader_options(CLI::App& app, CaptureConvertArgs& a) {
  app.add_option("--meta", a.meta, "Ouster capture (.pcap): the sensor's metadata JSON");
  app.add_option("--sensor", a.sensor, "Velodyne or Hesai capture (.pcap): vlp16, vlp32c, hdl32, hdl64 or pandar64");
  app.add_option("--return", a.echo, "Velodyne and Hesai dual-return captures: strongest (default) or last");
  app.add_option("--calibration", a.calibration,
                 "Velodyne per-laser table (JSON: elevation_deg, azimuth_offset_deg, distance_offset_m; "
                 "HDL-64E units need their own) or Hesai angle-correction CSV (channel,elevation,azimuth)");
  app.add_option("--port", a.port, "UDP port of the lidar packets (default: the metadata's, or 2368)");
}

void add_capture_options(CLI::App& app, CaptureConvertArgs& a) {
  add_capture_reader_options(app, a);
  app.add_option("--frame", a.frame, "capture to one file: the K-th complete frame (0, the default, = the first)");
  app.add_option("--format", a.format, "a capture or a folder to a folder: npy (default: a capture's range images, a folder's "
                 "files as single-file convert makes them), rimg, bin, pcd or ply");
}

int run_convert_capture(const CaptureConvertArgs& a, const std::string& in, const std::string& out,
                        const WriteOptions& wo, bool npy_points, int image_cols) {
  using namespace convert_capture_impl;
  const CaptureOptions opt = capture_options(a, in, image_cols);
  if (out.empty()) throw UsageError("no output given");
  return is_folder_target(out) ? to_folder(a, opt, in, out, wo, npy_points) : to_file(a, opt, in, out, wo, npy_points);
}

}  // namespace tulip::cli
