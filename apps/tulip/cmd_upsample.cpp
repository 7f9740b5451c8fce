// `tulip upsample`: dense point clouds out of sparse scans (infer/upsampler.h).
#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>

#include "apps/tulip/command.h"
#include "apps/tulip/convert_capture.h"
#include "apps/tulip/options.h"
#include "apps/tulip/scan_folder.h"
#include "infer/shipped_models.h"
#include "infer/upsample_stream.h"
#include "infer/upsampler.h"
#include "lidar/npy.h"
#include "lidar/scan_io.h"
#include "util/error.h"
#include "util/png.h"
#include "util/progress.h"
#include "util/stop_signal.h"

namespace tulip {
namespace cmd_upsample {  // named per file: the CLI is a unity build

namespace fs = std::filesystem;

struct Args {
  UpsamplerOptions up;
  ReadOptions read;
  cli::CaptureConvertArgs capture;
  std::string input, output, format;
  bool range_image = false, sigma = false, quiet = false;
  int batch = 8;
};

const std::vector<std::string> kCloudFormats = {"ply", "pcd", "bin", "npy"};

bool known_cloud_format(const std::string& f) {
  return std::find(kCloudFormats.begin(), kCloudFormats.end(), f) != kCloudFormats.end();
}

// Extension without the dot, lower case.
std::string ext_of(const fs::path& p) {
  std::string e = p.extension().string();
  if (!e.empty()) e.erase(0, 1);
  for (char& c : e) c = char(std::tolower(static_cast<unsigned char>(c)));
  return e;
}

// Writes the cloud at `cloud_path` and the requested side files beside it
// (<base>_range.npy/.png, <base>_sigma.npy).
void write_outputs(const Args& a, const Upsampler& up, const UpsampleResult& r, const fs::path& cloud_path,
                   Durability d = Durability::Now) {
  WriteOptions wo;
  wo.durability = d;
  write_scan(cloud_path.string(), r.cloud, wo);
  const fs::path base = cloud_path.parent_path() / cloud_path.stem();
  const SensorProfile& p = up.high_profile();
  if (a.range_image) {
    write_range_image(base.string() + "_range.npy", r.image, d);
    write_range_png(base.string() + "_range.png", r.image.range, p.rows, p.cols, p.max_range, p.rows_ascend(), d);
  }
  if (a.sigma) write_npy(base.string() + "_sigma.npy", r.sigma.data(), {size_t(p.rows), size_t(p.cols)}, d);
}

void print_result(const std::string& in, const UpsampleResult& r, const Upsampler& up, const fs::path& out,
                  const std::string& rows_from) {
  const SensorProfile &lo = up.low_profile(), &hi = up.high_profile();
  std::printf("%s: rows from %s\n", in.c_str(), rows_from.c_str());
  std::printf("%s: %dx%d -> %dx%d, %zu points", in.c_str(), lo.rows, lo.cols, hi.rows, hi.cols, r.cloud.size());
  if (up.options().mc_passes > 0) std::printf(", %zu uncertain pixels dropped", r.uncertain);
  std::printf(", %zu outside the valid range; wrote %s\n", r.out_of_range, out.string().c_str());
}

int run_file(const Args& a, Upsampler& up) {
  std::string fmt = a.format;
  const std::string out_ext = ext_of(a.output);
  if (fmt.empty()) fmt = out_ext;
  if (!known_cloud_format(fmt))
    throw UsageError("--out " + a.output + ": name it .ply, .pcd, .bin or .npy, or give --format");
  if (!out_ext.empty() && known_cloud_format(out_ext) && out_ext != fmt)
    throw UsageError("--out " + a.output + " has extension ." + out_ext + " but --format is " + fmt);
  fs::path out = a.output;
  if (out_ext != fmt) out += "." + fmt;
  std::string rows_from;
  const UpsampleResult r = up.upsample(std::vector<RangeImage>{up.read_input(a.input, &rows_from, a.read)}, 1)[0];
  write_outputs(a, up, r, out);
  print_result(a.input, r, up, out, rows_from);
  return 0;
}

// The stream's on_error: cli::report_skipped.
std::function<void(size_t, const std::string&)> report_skipped(Progress& line) {
  return [&line](size_t, const std::string& why) { cli::report_skipped(line, why); };
}

// After each frame: a stop request (SIGINT, SIGTERM) or a failed commit
// stops the run (neither is that frame's failure: the frames before it are
// in the commit too); else the frames so far are committed when due.
void commit_or_stop(StagedFolder& staged) {
  if (stop_requested()) throw Interrupted("a stop was requested");
  try {
    staged.commit_if_due();
  } catch (const DataError& e) {
    throw std::runtime_error(e.what());
  }
}

// The format of a folder's or a capture's clouds: --format, default ply.
std::string stream_format(const Args& a) {
  const std::string fmt = a.format.empty() ? "ply" : a.format;
  if (!known_cloud_format(fmt)) throw UsageError("--format must be ply, pcd, bin or npy, not '" + fmt + "'");
  return fmt;
}

// What a folder's run did; its exit code (1 when a file failed).
int folder_summary(const Args& a, const std::string& fmt, size_t files, size_t failed, size_t points,
                   const std::map<std::string, size_t>& rows_from) {
  for (const auto& [how, n] : rows_from) std::printf("rows from %s: %zu files\n", how.c_str(), n);
  std::printf("upsampled %zu of %zu files from %s to %s (%s, %.0f points per cloud on average)\n", files - failed,
              files, a.input.c_str(), a.output.c_str(), fmt.c_str(),
              files > failed ? double(points) / double(files - failed) : 0.0);
  if (failed == 0) return 0;
  std::fprintf(stderr, "error: %zu of %zu files failed\n", failed, files);
  return 1;
}

int run_folder(const Args& a, Upsampler& up) {
  const std::string fmt = stream_format(a);
  const std::vector<fs::path> files = cli::scan_files(a.input);
  cli::make_output_folder(a.input, a.output);
  const cli::OutputNames out_name(files);
  std::mutex rows_mu;
  // A batch at a time, written while the next is read and run
  // (infer/upsample_stream.h); the files are synced together and appear
  // about every 0.25 s.
  StagedFolder staged(a.output, StagedFolder::Reveal::AtEachCommit);
  size_t points = 0;
  Progress line;
  std::map<std::string, size_t> rows_from;  // how each file's rows were placed -> files
  StreamOptions so;
  so.batch = a.batch;
  StreamStats st;
  try {
    install_stop_handlers();
    st = upsample_stream(
        up, files.size(),
        [&](size_t i) {
          std::string how;
          RangeImage low = up.read_input(files[i].string(), &how, a.read);
          std::lock_guard<std::mutex> lock(rows_mu);
          ++rows_from[how];
          return low;
        },
        [&](size_t i, const UpsampleResult& r) {
          write_outputs(a, up, r, staged.file(out_name(files[i], fmt)), Durability::Deferred);
          points += r.cloud.size();
          commit_or_stop(staged);
        },
        report_skipped(line),
        [&](const StreamStats& s) {
          if (!a.quiet)
            line.update(strprintf("upsample: %zu/%zu files, %zu failed, %.2f files/s", s.frames + s.failed,
                                  files.size(), s.failed, s.wall_s > 0 ? double(s.frames) / s.wall_s : 0.0));
        },
        so);
  } catch (const Interrupted&) {
    staged.publish();
    line.finish();
    throw Interrupted("the files finished so far are in " + a.output);
  } catch (...) {
    staged.publish();  // the files finished before the error are kept
    throw;
  }
  staged.publish();
  line.finish();
  return folder_summary(a, fmt, files.size(), st.failed, points, rows_from);
}

// A capture's complete frames to <out>/000000.<fmt>, ...: written to a hidden
// folder first, so a capture damaged halfway leaves nothing; a frame that
// cannot be placed is skipped and counted, as a folder's files are.
int run_capture(const Args& a, Upsampler& up) {
  const std::string fmt = stream_format(a);
  const CaptureOptions opt = cli::capture_options(a.capture, a.input, 0);
  StagedFolder staged(cli::folder_target(a.output), StagedFolder::Reveal::AtPublish);
  std::map<std::string, size_t> rows_from;
  Progress line;
  StreamOptions so;
  so.batch = a.batch;
  StreamStats st;
  try {
    install_stop_handlers();
    st = upsample_capture(
        up, a.input, opt,
        [&](size_t i, const UpsampleResult& r) {
          write_outputs(a, up, r, staged.file(strprintf("%06zu.", i) + fmt), Durability::Deferred);
          commit_or_stop(staged);
        },
        report_skipped(line),
        [&](const StreamStats& s) {
          if (!a.quiet)
            line.update(strprintf("upsample: %zu frames, %zu failed, %.2f frames/s", s.frames + s.failed, s.failed,
                                  s.wall_s > 0 ? double(s.frames) / s.wall_s : 0.0));
        },
        so, &rows_from);
  } catch (const Interrupted&) {
    line.finish();
    throw cli::capture_stopped(staged.target());
  }
  if (st.frames == 0) throw file_error(a.input, "no frame could be upsampled (" + std::to_string(st.failed) + " failed)");
  const auto publish_start = std::chrono::steady_clock::now();
  staged.publish();
  const double wall_s = st.wall_s + std::chrono::duration<double>(std::chrono::steady_clock::now() - publish_start).count();
  line.finish();
  for (const auto& [how, n] : rows_from) std::printf("rows from %s: %zu frames\n", how.c_str(), n);
  std::printf("upsampled %zu of %zu complete frames of %s to %s/ (%s, %.2f frames/s)\n", st.frames,
              st.frames + st.failed, a.input.c_str(), staged.target().string().c_str(), fmt.c_str(),
              wall_s > 0 ? double(st.frames) / wall_s : 0.0);
  if (st.failed) std::fprintf(stderr, "error: %zu of %zu frames failed\n", st.failed, st.frames + st.failed);
  return st.failed ? 1 : 0;
}

int run(Args& a) {
  if (a.batch < 1) throw UsageError("--batch must be >= 1");
  if (a.sigma && a.up.mc_passes == 0) throw UsageError("--sigma needs Monte-Carlo dropout (--mc N)");
  std::error_code ec;
  if (!fs::exists(a.input, ec)) throw file_error(a.input, "no such file or folder");
  if (a.up.checkpoint.empty()) {
    a.up.checkpoint = require_shipped_model(a.up.profile, "--checkpoint");
    std::printf("model: %s (shipped for profile %s)\n", a.up.checkpoint.c_str(), a.up.profile.c_str());
  }
  const bool capture = a.capture.given() || is_capture_path(a.input);
  if (capture && !a.capture.given())
    throw UsageError(a.input + " is a capture: give --meta META.json (Ouster) or --sensor MODEL (Velodyne)");
  const bool folder = !capture && fs::is_directory(a.input, ec);
  if (!capture && !folder) cli::check_output_file(a.output);
  Upsampler up(a.up);
  if (capture) return run_capture(a, up);
  return folder ? run_folder(a, up) : run_file(a, up);
}

cli::Registrar reg(
    {"upsample", "Upsample LiDAR scans (or low-res range images, or folders of them) to dense point clouds",
     [](CLI::App& app) -> std::function<int()> {
       auto a = std::make_shared<Args>();
       cli::add_model_options(app, a->up);
       app.add_option("--input", a->input,
                      "A scan (.bin .pcd .ply .npy points), a range image in metres (.npy H x W[x2], .rimg; "
                      "low-res, or full-res whose rows 0, f, 2f, ... are used), a folder of them, or a "
                      "capture (.pcap with --meta or --sensor: its complete frames)")
           ->required();
       cli::add_output(app, a->output, "Output cloud file, or folder when --input is a folder or a capture")
           ->required();
       cli::add_capture_reader_options(app, a->capture);
       app.add_option("--fields", a->read.bin_fields,
                      "Raw .bin record layout, e.g. xyzi, xyzir, xyzirt (default: by name: KITTI xyzi, nuScenes "
                      "*.pcd.bin xyzir)");
       cli::add_profile(app, a->up.profile)
           ->capture_default_str();
       app.add_option("--format", a->format, "Cloud format: ply, pcd, bin, npy (default: the --out extension; "
                                             "ply for folders)");
       app.add_flag("--range-image", a->range_image,
                    "Also write the predicted range image, <output>_range.npy (H x W x 2, m) and .png");
       app.add_flag("--sigma", a->sigma, "Also write the MC sigma map, <output>_sigma.npy (H x W, m; needs --mc)");
       app.add_option("--batch", a->batch, "Frames per network call for folders and captures (without MC)")
           ->capture_default_str();
       cli::add_quiet(app, a->quiet);
       return [a] { return run(*a); };
     }});

}  // namespace cmd_upsample
}  // namespace tulip
