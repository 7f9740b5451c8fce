#include "util/png.h"

#include <png.h>

#include <algorithm>
#include <cmath>
#include <sstream>

#include "util/atomic_file.h"
#include "util/error.h"

namespace tulip {

namespace {
void png_write_to_stream(png_structp png, png_bytep data, png_size_t len) {
  static_cast<std::ostream*>(png_get_io_ptr(png))->write(reinterpret_cast<const char*>(data),
                                                          static_cast<std::streamsize>(len));
}
void png_flush_stream(png_structp) {}

// Polynomial fit of Google's Turbo colormap (Mikhailov 2019), t in [0, 1].
void turbo(float t, uint8_t* out) {
  t = std::clamp(t, 0.f, 1.f);
  const float r = 0.13572138f + t * (4.61539260f + t * (-42.66032258f + t * (132.13108234f + t * (-152.94239396f + t * 59.28637943f))));
  const float g = 0.09140261f + t * (2.19418839f + t * (4.84296658f + t * (-14.18503333f + t * (4.27729857f + t * 2.82956604f))));
  const float b = 0.10667330f + t * (12.64194608f + t * (-60.58204836f + t * (110.36276771f + t * (-89.90310912f + t * 27.34824973f))));
  out[0] = static_cast<uint8_t>(std::clamp(r, 0.f, 1.f) * 255.f + 0.5f);
  out[1] = static_cast<uint8_t>(std::clamp(g, 0.f, 1.f) * 255.f + 0.5f);
  out[2] = static_cast<uint8_t>(std::clamp(b, 0.f, 1.f) * 255.f + 0.5f);
}
}  // namespace

void write_png_rgb(const std::string& path, int width, int height, const std::vector<uint8_t>& rgb,
                   Durability durability) {
  if (width <= 0 || height <= 0 || rgb.size() != size_t(width) * height * 3)
    throw file_error(path, "PNG buffer does not match " + std::to_string(width) + "x" + std::to_string(height));
  write_atomic(path, [&](std::ostream& os) {
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
    png_infop info = png ? png_create_info_struct(png) : nullptr;
    if (!png || !info) throw file_error(path, "libpng initialisation failed");
    if (setjmp(png_jmpbuf(png))) {
      png_destroy_write_struct(&png, &info);
      throw file_error(path, "libpng failed while writing");
    }
    png_set_write_fn(png, &os, png_write_to_stream, png_flush_stream);
    png_set_IHDR(png, info, width, height, 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
                 PNG_FILTER_TYPE_DEFAULT);
    png_write_info(png, info);
    for (int y = 0; y < height; ++y)
      png_write_row(png, const_cast<png_bytep>(rgb.data() + size_t(y) * width * 3));
    png_write_end(png, nullptr);
    png_destroy_write_struct(&png, &info);
  }, durability);
}

std::vector<uint8_t> colorize(const std::vector<float>& values, int rows, int cols, float lo, float hi) {
  std::vector<uint8_t> rgb(size_t(rows) * cols * 3, 0);
  const float span = hi > lo ? hi - lo : 1.f;
  for (size_t i = 0; i < size_t(rows) * cols; ++i) {
    const float v = values[i];
    if (!(v > 0.f) || !std::isfinite(v)) continue;
    turbo((v - lo) / span, &rgb[i * 3]);
  }
  return rgb;
}

void write_range_png(const std::string& path, const std::vector<float>& values, int rows, int cols, float hi,
                     bool row0_bottom, Durability durability) {
  std::vector<float> v = values;
  if (row0_bottom)
    for (int r = 0; r < rows; ++r)
      std::copy(values.begin() + size_t(rows - 1 - r) * cols, values.begin() + size_t(rows - r) * cols,
                v.begin() + size_t(r) * cols);
  // Sqrt scaling shows near structure and far range on one picture.
  for (auto& x : v) x = x > 0 ? std::sqrt(std::min(x, hi) / hi) : 0.f;
  write_png_rgb(path, cols, rows, colorize(v, rows, cols, 0.f, 1.f), durability);
}

}  // namespace tulip
