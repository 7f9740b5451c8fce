#include "lidar/npy.h"

#include <cstdint>
#include <cstring>
#include <limits>
#include <sstream>

#include "util/atomic_file.h"
#include "util/error.h"

namespace tulip {

size_t NpyArray::size() const {
  size_t n = 1;
  for (size_t s : shape) n *= s;
  return n;
}

float half_to_float(uint16_t h) {
  uint32_t sign = (h & 0x8000u) << 16, exp = (h >> 10) & 0x1f, mant = h & 0x3ff;
  uint32_t bits;
  if (exp == 0) {
    if (mant == 0) {
      bits = sign;
    } else {  // subnormal: renormalize
      int e = -1;
      do {
        mant <<= 1;
        ++e;
      } while (!(mant & 0x400));
      bits = sign | (uint32_t(127 - 15 - e) << 23) | ((mant & 0x3ff) << 13);
    }
  } else if (exp == 31) {
    bits = sign | 0x7f800000u | (mant << 13);
  } else {
    bits = sign | ((exp + 127 - 15) << 23) | (mant << 13);
  }
  float f;
  std::memcpy(&f, &bits, 4);
  return f;
}

// Round to nearest even; overflow -> inf, tiny -> subnormal/zero.
uint16_t float_to_half(float f) {
  uint32_t x;
  std::memcpy(&x, &f, 4);
  const uint32_t sign = (x >> 16) & 0x8000u;
  const uint32_t exp = (x >> 23) & 0xff;
  uint32_t mant = x & 0x7fffffu;
  if (exp == 0xff) return uint16_t(sign | 0x7c00u | (mant ? 0x200u : 0));  // inf / nan
  const int e = int(exp) - 127 + 15;
  if (e >= 31) return uint16_t(sign | 0x7c00u);
  if (e <= 0) {
    if (e < -10) return uint16_t(sign);
    mant |= 0x800000u;
    const int shift = 14 - e;
    uint32_t h = mant >> shift;
    const uint32_t rem = mant & ((1u << shift) - 1), half = 1u << (shift - 1);
    if (rem > half || (rem == half && (h & 1))) ++h;
    return uint16_t(sign | h);
  }
  uint32_t h = (uint32_t(e) << 10) | (mant >> 13);
  const uint32_t rem = mant & 0x1fffu;
  if (rem > 0x1000u || (rem == 0x1000u && (h & 1))) ++h;  // may carry into the exponent: correct
  return uint16_t(sign | h);
}

namespace {

// Value of key `key` in the header dict text, e.g. 'descr': '<f4'.
std::string dict_value(const std::string& h, const std::string& key, const std::string& name) {
  auto k = h.find("'" + key + "'");
  if (k == std::string::npos) throw file_error(name, "npy header has no '" + key + "' field");
  auto c = h.find(':', k);
  if (c == std::string::npos) throw file_error(name, "npy header is malformed near '" + key + "'");
  size_t p = c + 1;
  while (p < h.size() && h[p] == ' ') ++p;
  if (p >= h.size()) throw file_error(name, "npy header is malformed near '" + key + "'");
  if (h[p] == '\'') {
    auto e = h.find('\'', p + 1);
    if (e == std::string::npos) throw file_error(name, "npy header has an unterminated string");
    return h.substr(p + 1, e - p - 1);
  }
  if (h[p] == '(') {
    auto e = h.find(')', p);
    if (e == std::string::npos) throw file_error(name, "npy header has an unterminated shape tuple");
    return h.substr(p + 1, e - p - 1);
  }
  auto e = h.find_first_of(",}", p);
  return h.substr(p, e - p);
}

}  // namespace

NpyArray parse_npy(const std::string& b, const std::string& name) {
  if (b.size() < 10 || std::memcmp(b.data(), "\x93NUMPY", 6) != 0)
    throw file_error(name, "not a .npy file (bad magic)");
  const unsigned major = static_cast<unsigned char>(b[6]);
  size_t hlen, hstart;
  if (major == 1) {
    hlen = static_cast<unsigned char>(b[8]) | (static_cast<unsigned char>(b[9]) << 8);
    hstart = 10;
  } else if (major == 2 || major == 3) {
    if (b.size() < 12) throw file_error(name, "truncated .npy header");
    hlen = 0;
    for (int i = 0; i < 4; ++i) hlen |= size_t(static_cast<unsigned char>(b[8 + i])) << (8 * i);
    hstart = 12;
  } else {
    throw file_error(name, "unsupported .npy format version " + std::to_string(major));
  }
  if (hstart + hlen > b.size()) throw file_error(name, "truncated .npy header");
  const std::string h = b.substr(hstart, hlen);

  NpyArray a;
  a.dtype = dict_value(h, "descr", name);
  const std::string fo = dict_value(h, "fortran_order", name);
  bool fortran;
  if (fo.find("True") != std::string::npos) fortran = true;
  else if (fo.find("False") != std::string::npos) fortran = false;
  else throw file_error(name, "npy header has a bad fortran_order value '" + fo + "'");

  std::stringstream ss(dict_value(h, "shape", name));
  std::string tok;
  while (std::getline(ss, tok, ',')) {
    size_t s = tok.find_first_not_of(' ');
    if (s == std::string::npos) continue;
    try {
      long long v = std::stoll(tok.substr(s));
      if (v < 0) throw std::invalid_argument("neg");
      a.shape.push_back(static_cast<size_t>(v));
    } catch (const std::exception&) {
      throw file_error(name, "npy header has a bad shape entry '" + tok + "'");
    }
  }

  const std::string& d = a.dtype;
  if (d.size() < 3) throw file_error(name, "unsupported npy dtype '" + d + "'");
  const char order = d[0], kind = d[1];
  int width;
  try {
    width = std::stoi(d.substr(2));
  } catch (const std::exception&) {
    throw file_error(name, "unsupported npy dtype '" + d + "'");
  }
  if (order == '>' && width > 1) throw file_error(name, "big-endian npy dtype '" + d + "' is not supported");
  const bool ok = (kind == 'f' && (width == 2 || width == 4 || width == 8)) ||
                  ((kind == 'i' || kind == 'u') && (width == 1 || width == 2 || width == 4 || width == 8)) ||
                  (kind == 'b' && width == 1);
  if (!ok) throw file_error(name, "unsupported npy dtype '" + d + "' (need float16/32/64 or integer)");

  size_t n = 1;
  for (size_t s : a.shape) {
    if (s != 0 && n > std::numeric_limits<size_t>::max() / s) throw file_error(name, "npy shape overflows");
    n *= s;
  }
  if (n > std::numeric_limits<size_t>::max() / size_t(width)) throw file_error(name, "npy shape overflows");
  const size_t data_start = hstart + hlen;
  const size_t need = n * size_t(width);
  if (b.size() - data_start < need)
    throw file_error(name, "truncated .npy data: expected " + std::to_string(need) + " bytes, found " +
                               std::to_string(b.size() - data_start));
  if (b.size() - data_start > need)
    throw file_error(name, "oversized .npy file: " + std::to_string(b.size() - data_start - need) +
                               " bytes after the data");

  std::vector<float> flat(n);
  const char* p = b.data() + data_start;
  for (size_t i = 0; i < n; ++i, p += width) {
    float v = 0;
    if (kind == 'f') {
      if (width == 2) { uint16_t x; std::memcpy(&x, p, 2); v = half_to_float(x); }
      else if (width == 4) std::memcpy(&v, p, 4);
      else { double x; std::memcpy(&x, p, 8); v = static_cast<float>(x); }
    } else if (kind == 'i') {
      if (width == 1) v = static_cast<int8_t>(*p);
      else if (width == 2) { int16_t x; std::memcpy(&x, p, 2); v = x; }
      else if (width == 4) { int32_t x; std::memcpy(&x, p, 4); v = static_cast<float>(x); }
      else { int64_t x; std::memcpy(&x, p, 8); v = static_cast<float>(x); }
    } else {
      if (width == 1) v = static_cast<uint8_t>(*p);
      else if (width == 2) { uint16_t x; std::memcpy(&x, p, 2); v = x; }
      else if (width == 4) { uint32_t x; std::memcpy(&x, p, 4); v = static_cast<float>(x); }
      else { uint64_t x; std::memcpy(&x, p, 8); v = static_cast<float>(x); }
    }
    flat[i] = v;
  }

  if (fortran && a.shape.size() > 1) {
    // Fortran order: first index fastest. Re-index into C order.
    const size_t nd = a.shape.size();
    std::vector<size_t> idx(nd, 0);
    a.data.resize(n);
    for (size_t f = 0; f < n; ++f) {
      size_t c = 0;
      for (size_t k = 0; k < nd; ++k) c = c * a.shape[k] + idx[k];
      a.data[c] = flat[f];
      for (size_t k = 0; k < nd; ++k) {
        if (++idx[k] < a.shape[k]) break;
        idx[k] = 0;
      }
    }
  } else {
    a.data = std::move(flat);
  }
  return a;
}

NpyArray read_npy(const std::string& path) { return parse_npy(read_file(path), path); }

std::string encode_npy(const float* data, const std::vector<size_t>& shape) {
  std::string sh = "(";
  size_t n = 1;
  for (size_t i = 0; i < shape.size(); ++i) {
    sh += std::to_string(shape[i]);
    sh += (shape.size() == 1 || i + 1 < shape.size()) ? "," : "";
    if (i + 1 < shape.size()) sh += " ";
    n *= shape[i];
  }
  sh += ")";
  std::string h = "{'descr': '<f4', 'fortran_order': False, 'shape': " + sh + ", }";
  // Pad so that the data starts on a 64-byte boundary, header ends in '\n'.
  while ((10 + h.size() + 1) % 64 != 0) h += ' ';
  h += '\n';
  std::string out = "\x93NUMPY";
  out += char(1);
  out += char(0);
  out += char(h.size() & 0xff);
  out += char((h.size() >> 8) & 0xff);
  out += h;
  out.append(reinterpret_cast<const char*>(data), n * sizeof(float));
  return out;
}

void write_npy(const std::string& path, const float* data, const std::vector<size_t>& shape) {
  write_atomic(path, encode_npy(data, shape));
}

}  // namespace tulip
