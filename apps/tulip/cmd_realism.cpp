// `tulip realism`: how much simulated scans look like real ones (eval/realism.h).
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "apps/tulip/command.h"
#include "apps/tulip/scan_folder.h"
#include "apps/tulip/shared_options.h"
#include "eval/realism.h"
#include "lidar/scan_io.h"
#include "sim/lasers.h"
#include "util/atomic_file.h"
#include "util/error.h"

namespace fs = std::filesystem;

namespace tulip {
namespace cmd_realism {  // named per file: the CLI is a unity build

struct Args {
  std::string real, sim, profile = "kitti", out;
  size_t limit = 0;
  bool lasers = false;
};

// The point-cloud files of a folder (or of its train/ val/), for --lasers.
std::vector<PointCloud> read_clouds(const std::string& dir, size_t limit) {
  std::vector<fs::path> files;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const ScanFormat f = format_from_extension(e.path().string());
    if (e.is_regular_file(ec) && (f == ScanFormat::Bin || f == ScanFormat::Pcd || f == ScanFormat::Ply))
      files.push_back(e.path());
  }
  if (ec) throw file_error(dir, "cannot list the folder: " + ec.message());
  std::sort(files.begin(), files.end());
  if (limit > 0 && files.size() > limit) files.resize(limit);
  if (files.empty())
    throw file_error(dir, "--lasers needs point clouds stored ring by ring (.bin .pcd .ply)");
  std::vector<PointCloud> clouds;
  for (const fs::path& f : files) clouds.push_back(read_scan(f.string()));
  return clouds;
}

// The real scans' per-ring cones beside the lasers the simulator fires.
void print_lasers(const Args& a, const SensorProfile& p) {
  const LaserSensor sim = laser_sensor(p);
  const int rings = sim.empty() ? p.full_rows : int(sim.lasers.size());
  const std::vector<Laser> fit = fit_lasers(read_clouds(a.real, a.limit), rings);
  std::printf("%-5s %12s %12s %12s %12s\n", "ring", "real elev", "sim elev", "real z (m)", "sim z (m)");
  for (int k = 0; k < rings; ++k) {
    const bool has = size_t(k) < sim.lasers.size();
    std::printf("%-5d %12.3f %12s %12.4f %12s\n", k, fit[size_t(k)].elevation_deg,
                has ? std::to_string(sim.lasers[size_t(k)].elevation_deg).c_str() : "-",
                fit[size_t(k)].z_offset_m,
                has ? std::to_string(sim.lasers[size_t(k)].z_offset_m).c_str() : "-");
  }
}

void write_outputs(const std::string& out, const RealismReport& r) {
  cli::create_output_folder(out);
  write_atomic((fs::path(out) / "report.json").string(), realism_json(r).dump(1) + "\n");
  write_atomic((fs::path(out) / "report.txt").string(), realism_table(r));
  write_realism_png((fs::path(out) / "realism.png").string(), r);
}

int run(const Args& a) {
  const SensorProfile p = resolve_profile(a.profile);
  if (a.lasers) {
    print_lasers(a, p);
    return 0;
  }
  if (a.sim.empty()) throw UsageError("--sim: a folder of simulated scans is required (or --lasers)");
  const std::vector<RangeImage> real = read_image_folder(a.real, p, a.limit);
  const std::vector<RangeImage> sim = read_image_folder(a.sim, p, a.limit);
  const RealismReport r = compare_realism(real, sim);
  std::printf("real: %s, simulated: %s, profile %s\n%s", a.real.c_str(), a.sim.c_str(), p.name.c_str(),
              realism_table(r).c_str());
  if (!a.out.empty()) {
    write_outputs(a.out, r);
    std::printf("wrote %s/report.json, report.txt, realism.png\n", a.out.c_str());
  }
  return 0;
}

cli::Registrar reg(
    {"realism", "How much simulated scans look like real ones: per-statistic distances and a summary",
     [](CLI::App& app) -> std::function<int()> {
       auto a = std::make_shared<Args>();
       app.add_option("--real", a->real,
                      "Folder of real scans (.bin .pcd .ply) or range images (.npy H x W x 2, metres); "
                      "DIR/train and DIR/val are read when present")
           ->required();
       app.add_option("--sim", a->sim, "Folder of simulated scans or range images, as --real");
       cli::add_profile(app, a->profile, "both sets are projected with it")
           ->capture_default_str();
       cli::add_output(app, a->out, "Also write report.json, report.txt and realism.png here");
       app.add_option("--limit", a->limit, "At most this many files per set (0: all)");
       app.add_flag("--lasers", a->lasers,
                    "Print the per-ring elevation and origin height fitted to the real scans (stored "
                    "ring by ring, as KITTI .bin) beside the simulator's lasers");
       return [a] { return run(*a); };
     }});

}  // namespace cmd_realism
}  // namespace tulip
