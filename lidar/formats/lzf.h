// LZF, the byte format of liblzf (and so of PCL's `DATA binary_compressed`).
//
// A stream is a sequence of chunks, each opened by a control byte c:
//   c < 32   a literal run: the next c+1 bytes are copied to the output;
//   c >= 32  a back-reference: len = c >> 5 (7: add the next byte), then
//            offset = ((c & 31) << 8) + next byte + 1; len+2 bytes are copied
//            from `offset` bytes behind the end of the output so far (the
//            source may overlap what is being written: that encodes runs).
#pragma once
#include <cstddef>
#include <string>

namespace tulip {

// The largest output one input byte can produce: a 3-byte back-reference
// yields at most 264 bytes. Lets a reader reject a lying size before allocating.
constexpr size_t kLzfMaxExpansion = 88;

// Compresses `n` bytes. Never fails; incompressible data grows by 1/32.
std::string lzf_compress(const char* in, size_t n);

struct LzfResult {
  size_t produced = 0;          // bytes written to `out`
  const char* error = nullptr;  // null on success, else what was wrong
};

// Decompresses the whole stream into out[0, capacity). Safe on any input:
// fails (never reads or writes out of bounds) on a truncated chunk, a
// back-reference before the start of the output, or output beyond capacity.
LzfResult lzf_decompress(const char* in, size_t n, char* out, size_t capacity);

}  // namespace tulip
