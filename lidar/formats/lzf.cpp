#include "lidar/formats/lzf.h"

#include <cstdint>
#include <cstring>
#include <vector>

namespace tulip {

namespace {

constexpr size_t kMaxLiteral = 32;         // a literal control byte holds run-1 in 5 bits
constexpr size_t kMinMatch = 3;            // shorter matches cost more than literals
constexpr size_t kMaxMatch = 7 + 255 + 2;  // 3 bits + extra byte, plus the implied 2
constexpr size_t kMaxOffset = 8192;        // 13 bits, plus the implied 1
constexpr int kHashBits = 14;

uint32_t hash3(const unsigned char* p) {
  const uint32_t v = uint32_t(p[0]) << 16 | uint32_t(p[1]) << 8 | p[2];
  return (v * 2654435761u) >> (32 - kHashBits);
}

void emit_literals(std::string& out, const char* p, size_t n) {
  for (; n > 0;) {
    const size_t run = n < kMaxLiteral ? n : kMaxLiteral;
    out.push_back(char(run - 1));
    out.append(p, run);
    p += run;
    n -= run;
  }
}

// A back-reference of `len` bytes starting `dist` bytes back (1..8192).
void emit_match(std::string& out, size_t len, size_t dist) {
  const size_t l = len - 2, off = dist - 1;
  if (l < 7) {
    out.push_back(char((l << 5) | (off >> 8)));
  } else {
    out.push_back(char((7 << 5) | (off >> 8)));
    out.push_back(char(l - 7));
  }
  out.push_back(char(off & 0xff));
}

}  // namespace

std::string lzf_compress(const char* in, size_t n) {
  const auto* u = reinterpret_cast<const unsigned char*>(in);
  std::string out;
  out.reserve(n + n / kMaxLiteral + 16);
  // Last position + 1 where each 3-byte hash was seen (0 = never).
  std::vector<size_t> seen(size_t(1) << kHashBits, 0);
  size_t lit = 0, i = 0;
  while (i + kMinMatch <= n) {
    const uint32_t h = hash3(u + i);
    const size_t cand = seen[h];
    seen[h] = i + 1;
    if (cand == 0 || i - (cand - 1) > kMaxOffset || std::memcmp(u + cand - 1, u + i, kMinMatch) != 0) {
      ++i;
      continue;
    }
    const size_t ref = cand - 1, limit = n - i < kMaxMatch ? n - i : kMaxMatch;
    size_t len = kMinMatch;
    while (len < limit && u[ref + len] == u[i + len]) ++len;
    emit_literals(out, in + lit, i - lit);
    emit_match(out, len, i - ref);
    // Index the positions inside the match so later data can refer to them.
    for (size_t k = i + 1; k < i + len && k + kMinMatch <= n; ++k) seen[hash3(u + k)] = k + 1;
    i += len;
    lit = i;
  }
  emit_literals(out, in + lit, n - lit);
  return out;
}

LzfResult lzf_decompress(const char* in, size_t n, char* out, size_t capacity) {
  const auto* p = reinterpret_cast<const unsigned char*>(in);
  const unsigned char* const end = p + n;
  size_t o = 0;
  while (p < end) {
    const size_t c = *p++;
    if (c < 32) {
      const size_t run = c + 1;
      if (size_t(end - p) < run) return {o, "LZF literal run runs past the end of the stream"};
      if (capacity - o < run) return {o, "LZF data decompresses to more than the declared size"};
      std::memcpy(out + o, p, run);
      p += run;
      o += run;
      continue;
    }
    size_t len = c >> 5;
    if (len == 7) {
      if (p == end) return {o, "LZF back-reference is cut off at the end of the stream"};
      len += *p++;
    }
    len += 2;
    if (p == end) return {o, "LZF back-reference is cut off at the end of the stream"};
    const size_t dist = ((c & 0x1f) << 8) + *p++ + 1;
    if (dist > o) return {o, "LZF back-reference points before the start of the data"};
    if (capacity - o < len) return {o, "LZF data decompresses to more than the declared size"};
    // Byte by byte: source and destination overlap when dist < len.
    for (size_t k = 0; k < len; ++k, ++o) out[o] = out[o - dist];
  }
  return {o, nullptr};
}

}  // namespace tulip
