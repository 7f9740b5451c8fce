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

// The header dict's text; `data_start` is set to the first data byte.
std::string header_text(const std::string& b, const std::string& name, size_t& data_start) {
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
  data_start = hstart + hlen;
  return b.substr(hstart, hlen);
}

bool fortran_order(const std::string& h, const std::string& name) {
  const std::string fo = dict_value(h, "fortran_order", name);
  if (fo.find("True") != std::string::npos) return true;
  if (fo.find("False") != std::string::npos) return false;
  throw file_error(name, "npy header has a bad fortran_order value '" + fo + "'");
}

std::vector<size_t> parse_shape(const std::string& text, const std::string& name) {
  std::vector<size_t> shape;
  std::stringstream ss(text);
  std::string tok;
  while (std::getline(ss, tok, ',')) {
    size_t s = tok.find_first_not_of(' ');
    if (s == std::string::npos) continue;
    try {
      long long v = std::stoll(tok.substr(s));
      if (v < 0) throw std::invalid_argument("neg");
      shape.push_back(static_cast<size_t>(v));
    } catch (const std::exception&) {
      throw file_error(name, "npy header has a bad shape entry '" + tok + "'");
    }
  }
  return shape;
}

struct NpyType {
  char kind = 'f';  // f float, i signed, u unsigned, b bool
  int width = 4;    // bytes
};

NpyType parse_dtype(const std::string& d, const std::string& name) {
  if (d.size() < 3) throw file_error(name, "unsupported npy dtype '" + d + "'");
  NpyType t;
  const char order = d[0];
  t.kind = d[1];
  try {
    t.width = std::stoi(d.substr(2));
  } catch (const std::exception&) {
    throw file_error(name, "unsupported npy dtype '" + d + "'");
  }
  const int w = t.width;
  if (order == '>' && w > 1) throw file_error(name, "big-endian npy dtype '" + d + "' is not supported");
  const bool ok = (t.kind == 'f' && (w == 2 || w == 4 || w == 8)) ||
                  ((t.kind == 'i' || t.kind == 'u') && (w == 1 || w == 2 || w == 4 || w == 8)) ||
                  (t.kind == 'b' && w == 1);
  if (!ok) throw file_error(name, "unsupported npy dtype '" + d + "' (need float16/32/64 or integer)");
  return t;
}

// Elements of the shape, checked against overflow of the byte count.
size_t element_count(const std::vector<size_t>& shape, int width, const std::string& name) {
  size_t n = 1;
  for (size_t s : shape) {
    if (s != 0 && n > std::numeric_limits<size_t>::max() / s) throw file_error(name, "npy shape overflows");
    n *= s;
  }
  if (n > std::numeric_limits<size_t>::max() / size_t(width)) throw file_error(name, "npy shape overflows");
  return n;
}

template <class T>
float load_as_float(const char* p) {
  T x;
  std::memcpy(&x, p, sizeof x);
  return static_cast<float>(x);
}

float read_value(const char* p, NpyType t) {
  if (t.kind == 'f') {
    if (t.width == 2) {
      uint16_t x;
      std::memcpy(&x, p, 2);
      return half_to_float(x);
    }
    return t.width == 4 ? load_as_float<float>(p) : load_as_float<double>(p);
  }
  if (t.kind == 'i') {
    switch (t.width) {
      case 1: return load_as_float<int8_t>(p);
      case 2: return load_as_float<int16_t>(p);
      case 4: return load_as_float<int32_t>(p);
      default: return load_as_float<int64_t>(p);
    }
  }
  switch (t.width) {  // unsigned and bool
    case 1: return load_as_float<uint8_t>(p);
    case 2: return load_as_float<uint16_t>(p);
    case 4: return load_as_float<uint32_t>(p);
    default: return load_as_float<uint64_t>(p);
  }
}

// Fortran order (first index fastest) re-indexed into C order.
std::vector<float> to_c_order(const std::vector<float>& flat, const std::vector<size_t>& shape) {
  const size_t nd = shape.size();
  std::vector<size_t> idx(nd, 0);
  std::vector<float> out(flat.size());
  for (size_t f = 0; f < flat.size(); ++f) {
    size_t c = 0;
    for (size_t k = 0; k < nd; ++k) c = c * shape[k] + idx[k];
    out[c] = flat[f];
    for (size_t k = 0; k < nd; ++k) {
      if (++idx[k] < shape[k]) break;
      idx[k] = 0;
    }
  }
  return out;
}

}  // namespace

NpyArray parse_npy(const std::string& b, const std::string& name) {
  size_t data_start = 0;
  const std::string h = header_text(b, name, data_start);
  NpyArray a;
  a.dtype = dict_value(h, "descr", name);
  const bool fortran = fortran_order(h, name);
  a.shape = parse_shape(dict_value(h, "shape", name), name);
  const NpyType t = parse_dtype(a.dtype, name);
  const size_t n = element_count(a.shape, t.width, name), need = n * size_t(t.width);
  if (b.size() - data_start < need)
    throw file_error(name, "truncated .npy data: expected " + std::to_string(need) + " bytes, found " +
                               std::to_string(b.size() - data_start));
  if (b.size() - data_start > need)
    throw file_error(name, "oversized .npy file: " + std::to_string(b.size() - data_start - need) +
                               " bytes after the data");
  std::vector<float> flat(n);
  const char* p = b.data() + data_start;
  for (size_t i = 0; i < n; ++i, p += t.width) flat[i] = read_value(p, t);
  a.data = fortran && a.shape.size() > 1 ? to_c_order(flat, a.shape) : std::move(flat);
  return a;
}

NpyArray read_npy(const std::string& path) { return parse_npy(read_file(path), path); }

namespace {
// The v1 header of a '<f4' C-order array of `shape`.
std::string npy_header(const std::vector<size_t>& shape) {
  std::string sh = "(";
  for (size_t i = 0; i < shape.size(); ++i) {
    sh += std::to_string(shape[i]);
    sh += (shape.size() == 1 || i + 1 < shape.size()) ? "," : "";
    if (i + 1 < shape.size()) sh += " ";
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
  return out;
}
}  // namespace

std::string encode_npy(const float* data, const std::vector<size_t>& shape) {
  const size_t n = element_count(shape, sizeof(float), "npy array");
  return npy_header(shape).append(reinterpret_cast<const char*>(data), n * sizeof(float));
}

void write_npy(const std::string& path, const float* data, const std::vector<size_t>& shape, Durability durability) {
  const std::string head = npy_header(shape);
  const size_t n = element_count(shape, sizeof(float), path);
  write_atomic(path, {{head.data(), head.size()}, {data, n * sizeof(float)}}, durability);
}

}  // namespace tulip
