// `tulip convert IN OUT`: scan files to scan files, scans to range images and
// back, chosen by extension (the projections of docs/reference.md through --profile).
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <vector>

#include "apps/tulip/command.h"
#include "apps/tulip/convert_capture.h"
#include "apps/tulip/scan_folder.h"
#include "apps/tulip/shared_options.h"
#include "lidar/projection.h"
#include "lidar/scan_io.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/parallel_for.h"
#include "util/progress.h"
#include "util/stop_signal.h"

namespace tulip::cli {
namespace cmd_convert {  // named per file: the CLI is a unity build

namespace fs = std::filesystem;

struct ConvertArgs {
  std::string in, out, profile;
  bool ascii = false, normalized = false, points = false;
  int rows = 0, cols = 0;
  bool compress = false;  // PCD output as binary_compressed
  std::string fields;     // raw .bin layout of the input and of a .bin output
  CaptureConvertArgs capture;  // .pcap input: apps/tulip/convert_capture.h
};

// The layout options, checked against the formats they apply to.
void check_layout_options(const ConvertArgs& a, ScanFormat in_fmt, ScanFormat out_fmt) {
  if (a.compress && out_fmt != ScanFormat::Pcd)
    throw UsageError("--compress applies to .pcd output, not " + a.out);
  if (a.compress && a.ascii)
    throw UsageError("--compress and --ascii exclude each other (compressed PCD is binary)");
  if (!a.fields.empty() && in_fmt != ScanFormat::Bin && out_fmt != ScanFormat::Bin)
    throw UsageError("--fields applies to raw .bin files, and neither " + a.in + " nor " + a.out + " is one");
  if (!a.fields.empty()) bin_layout(a.in, a.fields);  // UsageError on a bad string, before any work
}

// How a scan file is laid out, for the summary line.
std::string layout_words(const std::string& path, ScanFormat f, const ConvertArgs& a, bool output) {
  if (f == ScanFormat::Bin) return bin_layout_name(bin_layout(path, a.fields));
  if (f == ScanFormat::Pcd && output)
    return a.compress ? "PCD binary_compressed" : a.ascii ? "PCD ascii" : "PCD binary";
  return f == ScanFormat::Pcd ? "PCD" : f == ScanFormat::Ply ? "PLY" : "npy";
}

// The profile for an image of rows x cols; a shape that does not fit is the
// input file's fault (exit 1), an unknown profile name the caller's (exit 2).
SensorProfile profile_for_image(const ConvertArgs& a, const RangeImage& img) {
  SensorProfile base = resolve_profile(a.profile);  // UsageError on unknown names
  try {
    return resolve_profile(a.profile, img.rows, img.cols);
  } catch (const UsageError& e) {
    throw file_error(a.in, "range image is " + std::to_string(img.rows) + " x " + std::to_string(img.cols) +
                               ", which does not fit profile " + base.name + " (" + e.what() + ")");
  }
}

// A range image in: a range image out, or its points (with --profile).
std::string convert_image(const ConvertArgs& a, const std::string& to, const WriteOptions& wo, bool out_image,
                          const std::string& arrow) {
  if (a.profile.empty() && !out_image) throw UsageError("--profile is needed to unproject " + a.in + " to points");
  if (a.profile.empty() && a.normalized)
    throw UsageError("--profile is needed to scale the normalized image " + a.in + " to metres");
  RangeImage img = read_range_image(a.in);
  if (!a.profile.empty()) {
    const SensorProfile p = profile_for_image(a, img);
    if (a.normalized)
      for (float& r : img.range) r *= p.max_range;
    if (!out_image) {
      write_scan(to, unproject(img, p), wo);
      return arrow + std::to_string(img.size()) + " points (" + p.name + " " + std::to_string(p.rows) + "x" +
             std::to_string(p.cols) + ", zeros included)";
    }
  }
  write_range_image(to, img, wo.durability);
  return arrow + std::to_string(img.rows) + "x" + std::to_string(img.cols) + " range image";
}

// Points in: points out, or their range image (with --profile).
std::string convert_cloud(const ConvertArgs& a, ScanFormat in_fmt, ScanFormat out_fmt, const std::string& to,
                          const WriteOptions& wo, bool out_image, const std::string& arrow) {
  const PointCloud cloud = read_scan(a.in, ReadOptions{in_fmt == ScanFormat::Bin ? a.fields : ""});
  if (!out_image) {
    write_scan(to, cloud, wo);
    return arrow + std::to_string(cloud.size()) + " points, " + layout_words(a.in, in_fmt, a, false) + " -> " +
           layout_words(a.out, out_fmt, a, true);
  }
  if (a.profile.empty()) throw UsageError("--profile is needed to project " + a.in + " to a range image");
  const SensorProfile p = resolve_profile(a.profile, a.rows, a.cols);
  ProjectStats st;
  RangeImage img;
  try {
    img = project(cloud, p, &st);
  } catch (const DataError& e) {
    throw file_error(a.in, e.what());
  }
  write_range_image(to, img, wo.durability);
  return arrow + p.name + " " + std::to_string(p.rows) + "x" + std::to_string(p.cols) + ", " +
         std::to_string(st.input) + " points, " + std::to_string(st.projected) + " projected, " +
         std::to_string(st.out_of_view) + " out of view, " + std::to_string(st.non_finite) + " non-finite skipped, " +
         std::to_string(st.overwritten) + " overwritten";
}

// One file: a.in converted as a.out names (its format, and the messages),
// written to `to` (a.out itself, or its place in a staged folder); the line
// that says what was done.
std::string convert_file(const ConvertArgs& a, const std::string& to, Durability durability) {
  const ScanFormat in_fmt = format_from_extension(a.in), out_fmt = format_from_extension(a.out);
  if (in_fmt == ScanFormat::Unknown)
    throw UsageError(a.in + ": unknown input format (expected .bin, .pcd, .ply, .npy or .rimg)");
  if (out_fmt == ScanFormat::Unknown)
    throw UsageError(a.out + ": unknown output format (expected .bin, .pcd, .ply, .npy or .rimg)");
  check_layout_options(a, in_fmt, out_fmt);
  WriteOptions wo{!a.ascii, a.compress, out_fmt == ScanFormat::Bin ? a.fields : ""};
  wo.durability = durability;
  const bool in_image = is_range_image_file(a.in);
  const bool out_image = out_fmt == ScanFormat::Rimg || (out_fmt == ScanFormat::Npy && !a.points &&
                                                         (in_image || !a.profile.empty()));
  const std::string arrow = a.in + " -> " + a.out + ": ";
  if (in_image) return convert_image(a, to, wo, out_image, arrow);
  return convert_cloud(a, in_fmt, out_fmt, to, wo, out_image, arrow);
}

// Files first .. first + n of the folder, on all cores; the errors of those
// that failed, in file order, "" for the others. A UsageError (the options,
// not the file) stops the run.
std::vector<std::string> convert_some(const ConvertArgs& a, const std::vector<fs::path>& files, size_t first, size_t n,
                                      const OutputNames& name_of, const std::string& fmt, const StagedFolder& staged) {
  std::vector<std::string> errors(n);
  parallel_for_each(n, 0, [&](size_t k) {
    const fs::path& in = files[first + k];
    const std::string name = name_of(in, fmt);
    ConvertArgs one = a;
    one.in = in.string(), one.out = (fs::path(a.out) / name).string();
    try {
      convert_file(one, staged.file(name), Durability::Deferred);
    } catch (const DataError& e) {
      errors[k] = e.what();
    }
  });
  return errors;
}

// Every scan or range image of the folder a.in to a.out/<stem>.<format>, a
// few files at a time: a file that fails is reported and skipped; results
// appear about every 0.25 s, each complete and on disk; Ctrl-C keeps those
// finished.
int convert_folder(const ConvertArgs& a) {
  if (a.capture.frame >= 0) throw UsageError("--frame picks a frame of a capture, not a file of the folder " + a.in);
  const std::string fmt = a.capture.format;
  if (format_from_extension("x." + fmt) == ScanFormat::Unknown)
    throw UsageError("--format must be npy, rimg, bin, pcd or ply, not '" + fmt + "'");
  const std::vector<fs::path> files = scan_files(a.in);
  make_output_folder(a.in, a.out);
  const OutputNames name_of(files);
  StagedFolder staged(a.out, StagedFolder::Reveal::AtEachCommit);
  Progress line;
  size_t failed = 0;
  install_stop_handlers();
  const size_t chunk = 16;  // files between two looks at the stop request and the commit
  try {
    for (size_t first = 0; first < files.size(); first += chunk) {
      if (stop_requested()) throw Interrupted("the files converted so far are in " + a.out);
      const size_t n = std::min(chunk, files.size() - first);
      for (const std::string& why : convert_some(a, files, first, n, name_of, fmt, staged)) {
        if (why.empty()) continue;
        ++failed;
        report_skipped(line, why);
      }
      staged.commit_if_due();  // not while files are written: convert_some has returned
      line.update(strprintf("convert: %zu/%zu files, %zu failed", first + n, files.size(), failed));
    }
  } catch (...) {
    staged.publish();  // the files finished before the stop or the error are kept
    throw;
  }
  staged.publish();
  line.finish();
  std::printf("converted %zu of %zu files from %s to %s (.%s)\n", files.size() - failed, files.size(), a.in.c_str(),
              a.out.c_str(), fmt.c_str());
  if (failed) std::fprintf(stderr, "error: %zu of %zu files failed\n", failed, files.size());
  return failed ? 1 : 0;
}

int run_convert(const ConvertArgs& a) {
  if (is_capture_path(a.in) || a.capture.given())
    return run_convert_capture(a.capture, a.in, a.out, WriteOptions{!a.ascii, a.compress, a.fields}, a.points, a.cols);
  std::error_code ec;
  if (fs::is_directory(a.in, ec)) return convert_folder(a);
  cli::check_output_file(a.out);
  std::cout << convert_file(a, a.out, Durability::Now) << "\n";
  return 0;
}

Registrar reg({"convert", "Convert scans between .bin/.pcd/.ply/.npy and to/from range images (.npy/.rimg)",
               [](CLI::App& app) {
                 auto a = std::make_shared<ConvertArgs>();
                 // The positionals are the --input / --out of the other commands.
                 app.add_option("IN,--input", a->in, "input scan or range image, a folder of them, or a capture")->required();
                 app.add_option("OUT,--out,--output", a->out,
                                "output file (the extension picks the format), or a folder for a folder or a capture")
                     ->required();
                 cli::add_profile(app, a->profile,
                                  "projects scans to range images (.npy/.rimg output) and unprojects images to points");
                 app.add_option("--rows", a->rows, "image rows when projecting (e.g. carla 32, kitti 16 = low-res)");
                 app.add_option("--cols", a->cols, "image columns when projecting (carla 1024/2048/4096)");
                 app.add_flag("--ascii", a->ascii, "write PCD/PLY as text instead of binary");
                 app.add_flag("--normalized", a->normalized,
                              "input image values are range/max_range (network files), not metres");
                 app.add_flag("--points", a->points, ".npy output holds N x 4 points, not a range image");
                 app.add_flag("--compress", a->compress, "write PCD as binary_compressed (PCL's LZF)");
                 app.add_option("--fields", a->fields,
                                "raw .bin layout of the input and of a .bin output, one float32 per letter: "
                                "x y z, i intensity, r ring, t time (default: xyzi = KITTI; xyzir = nuScenes "
                                "for .pcd.bin)");
                 app.footer(
                     "Examples:\n  tulip convert scan.bin scan.pcd\n"
                     "  tulip convert sweep.pcd.bin sweep.pcd --compress    (nuScenes x y z i ring)\n"
                     "  tulip convert scan.bin scan.pcd --fields xyzirt\n"
                     "  tulip convert scan.bin image.npy --profile kitti   (H x W x 2 range, intensity)\n"
                     "  tulip convert image.npy points.ply --profile kitti (one point per pixel)\n"
                     "  tulip convert Town01/32_2048/0001.rimg img.npy\n"
                     "  tulip convert velodyne/ pcds/ --format pcd         (every scan of a folder)");
                 add_capture_options(app, a->capture);
                 return [a] { return run_convert(*a); };
               }});

}  // namespace cmd_convert
}  // namespace tulip::cli
