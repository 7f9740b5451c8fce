// PNG output for previews and reports (libpng). Writes are atomic.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "util/atomic_file.h"  // Durability

namespace tulip {

// rgb: width*height*3 bytes, row-major, top row first.
void write_png_rgb(const std::string& path, int width, int height, const std::vector<uint8_t>& rgb,
                   Durability durability = Durability::Now);

// A scalar image (row-major, `rows` x `cols`, top row first) colour-mapped
// with a perceptual (turbo-like) map over [lo, hi]; values <= 0 are black.
std::vector<uint8_t> colorize(const std::vector<float>& values, int rows, int cols, float lo, float hi);

// Save a range image as PNG, row 0 at the bottom when `row0_bottom`
// (kitti/carla store the lowest beam first), values colour-mapped over [0, hi].
void write_range_png(const std::string& path, const std::vector<float>& values, int rows, int cols, float hi,
                     bool row0_bottom, Durability durability = Durability::Now);

}  // namespace tulip
