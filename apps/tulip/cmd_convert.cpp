// `tulip convert IN OUT`: scan files to scan files, scans to range images and
// back, chosen by extension (SPEC §1 projection through --profile).
#include <iostream>

#include "apps/tulip/command.h"
#include "lidar/projection.h"
#include "lidar/scan_io.h"
#include "util/error.h"

namespace tulip::cli {
namespace cmd_convert {  // named per file: the CLI is a unity build

struct ConvertArgs {
  std::string in, out, profile;
  bool ascii = false, normalized = false, points = false;
  int rows = 0, cols = 0;
};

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

int run_convert(const ConvertArgs& a) {
  const ScanFormat in_fmt = format_from_extension(a.in), out_fmt = format_from_extension(a.out);
  if (in_fmt == ScanFormat::Unknown)
    throw UsageError(a.in + ": unknown input format (expected .bin, .pcd, .ply, .npy or .rimg)");
  if (out_fmt == ScanFormat::Unknown)
    throw UsageError(a.out + ": unknown output format (expected .bin, .pcd, .ply, .npy or .rimg)");
  const WriteOptions wo{!a.ascii};
  const bool in_image = is_range_image_file(a.in);
  const bool out_image = out_fmt == ScanFormat::Rimg || (out_fmt == ScanFormat::Npy && !a.points &&
                                                         (in_image || !a.profile.empty()));

  if (in_image) {
    if (a.profile.empty() && !out_image) throw UsageError("--profile is needed to unproject " + a.in + " to points");
    if (a.profile.empty() && a.normalized)
      throw UsageError("--profile is needed to scale the normalized image " + a.in + " to metres");
    RangeImage img = read_range_image(a.in);
    if (!a.profile.empty()) {
      const SensorProfile p = profile_for_image(a, img);
      if (a.normalized)
        for (float& r : img.range) r *= p.max_range;
      if (!out_image) {
        write_scan(a.out, unproject(img, p), wo);
        std::cout << a.in << " -> " << a.out << ": " << img.size() << " points (" << p.name << " " << p.rows << "x"
                  << p.cols << ", zeros included)\n";
        return 0;
      }
    }
    write_range_image(a.out, img);
    std::cout << a.in << " -> " << a.out << ": " << img.rows << "x" << img.cols << " range image\n";
    return 0;
  }

  const PointCloud cloud = read_scan(a.in);
  if (!out_image) {
    write_scan(a.out, cloud, wo);
    std::cout << a.in << " -> " << a.out << ": " << cloud.size() << " points\n";
    return 0;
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
  write_range_image(a.out, img);
  std::cout << a.in << " -> " << a.out << ": " << p.name << " " << p.rows << "x" << p.cols << ", " << st.input
            << " points, " << st.projected << " projected, " << st.out_of_view << " out of view, " << st.non_finite
            << " non-finite skipped, " << st.overwritten << " overwritten\n";
  return 0;
}

Registrar reg({"convert", "Convert scans between .bin/.pcd/.ply/.npy and to/from range images (.npy/.rimg)",
               [](CLI::App& app) {
                 auto a = std::make_shared<ConvertArgs>();
                 app.add_option("IN", a->in, "input scan or range image")->required();
                 app.add_option("OUT", a->out, "output file; the extension picks the format")->required();
                 app.add_option("--profile,-p", a->profile,
                                "kitti, durlar, carla or a profile .json: projects scans to range images "
                                "(.npy/.rimg output) and unprojects images to points");
                 app.add_option("--rows", a->rows, "image rows when projecting (e.g. carla 32, kitti 16 = low-res)");
                 app.add_option("--cols", a->cols, "image columns when projecting (carla 1024/2048/4096)");
                 app.add_flag("--ascii", a->ascii, "write PCD/PLY as text instead of binary");
                 app.add_flag("--normalized", a->normalized,
                              "input image values are range/max_range (network files), not metres");
                 app.add_flag("--points", a->points, ".npy output holds N x 4 points, not a range image");
                 app.footer(
                     "Examples:\n  tulip convert scan.bin scan.pcd\n"
                     "  tulip convert scan.bin image.npy --profile kitti   (H x W x 2 range, intensity)\n"
                     "  tulip convert image.npy points.ply --profile kitti (one point per pixel)\n"
                     "  tulip convert Town01/32_2048/0001.rimg img.npy");
                 return [a] { return run_convert(*a); };
               }});

}  // namespace cmd_convert
}  // namespace tulip::cli
