// The C++ API in a few lines: load a checkpoint once, upsample scans.
//
//   upsample_scan CHECKPOINT SCAN OUT.ply [PROFILE] [MC_PASSES]
//
// SCAN is any LiDAR-layer file (.bin, .pcd, .ply, .npy points) or a low-res
// range image (.npy, .rimg). With MC_PASSES > 0 the prediction is the mean of
// that many Monte-Carlo dropout passes and uncertain pixels are dropped.
#include <cstdio>
#include <cstdlib>
#include <exception>

#include "infer/upsampler.h"
#include "lidar/scan_io.h"
#include "util/allocator.h"

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: %s CHECKPOINT SCAN OUT.ply [PROFILE] [MC_PASSES]\n", argv[0]);
    return 2;
  }
  tulip::keep_freed_memory();  // MC passes re-use their buffers instead of page-faulting them in
  try {
    tulip::UpsamplerOptions opt;
    opt.checkpoint = argv[1];
    if (argc > 4) opt.profile = argv[4];
    if (argc > 5) opt.mc_passes = std::atoi(argv[5]);
    tulip::Upsampler up(opt);  // loads the network once; reuse it for every scan

    // A scan file is projected with the low-res profile; a range image is used as is.
    const tulip::RangeImage low = up.read_input(argv[2]);
    const tulip::UpsampleResult r = up.upsample(std::vector<tulip::RangeImage>{low})[0];

    tulip::write_scan(argv[3], r.cloud);
    std::printf("%s: %dx%d -> %dx%d (%s), %zu points written to %s\n", argv[2], up.low_profile().rows,
                up.low_profile().cols, up.high_profile().rows, up.high_profile().cols, up.high_profile().name.c_str(),
                r.cloud.size(), argv[3]);
    if (opt.mc_passes > 0) std::printf("MC dropout: %zu uncertain pixels dropped\n", r.uncertain);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}
