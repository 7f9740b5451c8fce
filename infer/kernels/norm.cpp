#include "infer/kernels/norm.h"

#include <cmath>
#include <vector>
#if defined(__x86_64__)
#include <immintrin.h>
#endif

#include "infer/kernels/gemm.h"

namespace tulip::kernels {
namespace {

// Mean and 1 / sqrt(var + eps) of one row, two passes (the row is in L1).
struct Moments {
  float mean, rstd;
};

Moments row_moments(const float* x, int64_t c, float eps) {
  double s = 0;
  for (int64_t i = 0; i < c; ++i) s += x[i];
  const float mean = static_cast<float>(s / double(c));
  double v = 0;
  for (int64_t i = 0; i < c; ++i) v += double(x[i] - mean) * double(x[i] - mean);
  return {mean, static_cast<float>(1.0 / std::sqrt(v / double(c) + double(eps)))};
}

void norm_row(const NormArgs& a, const float* x, float* out) {
  const Moments m = row_moments(x, a.c, a.eps);
  for (int64_t i = 0; i < a.c; ++i) out[i] = (x[i] - m.mean) * m.rstd * a.weight[i] + a.bias[i];
}

#if defined(__x86_64__)
// GCC 12 warns that the intrinsics' own undefined operands (_mm512_undefined_*)
// may be used uninitialized where they are inlined (GCC bug 105593).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
__attribute__((target("avx512f"))) Moments row_moments16(const float* x, int64_t c, float eps) {
  __m512 s = _mm512_setzero_ps();
  for (int64_t i = 0; i < c; i += 16) s = _mm512_add_ps(s, _mm512_loadu_ps(x + i));
  const float mean = _mm512_reduce_add_ps(s) / float(c);
  const __m512 mv = _mm512_set1_ps(mean);
  __m512 v = _mm512_setzero_ps();
  for (int64_t i = 0; i < c; i += 16) {
    const __m512 d = _mm512_sub_ps(_mm512_loadu_ps(x + i), mv);
    v = _mm512_fmadd_ps(d, d, v);
  }
  return {mean, 1.0f / std::sqrt(_mm512_reduce_add_ps(v) / float(c) + eps)};
}
#pragma GCC diagnostic pop

// 16 normalized values of a row at `i`.
__attribute__((target("avx512f"), always_inline)) inline __m512 norm16(const NormArgs& a, const float* x, int64_t i,
                                                                     __m512 mean, __m512 rstd) {
  const __m512 y = _mm512_mul_ps(_mm512_sub_ps(_mm512_loadu_ps(x + i), mean), rstd);
  return _mm512_fmadd_ps(y, _mm512_loadu_ps(a.weight + i), _mm512_loadu_ps(a.bias + i));
}

// Rows of a multiple of 16 values, AVX-512.
__attribute__((target("avx512f,avx512bf16,avx512vl"))) void norm_rows16_bf16(const NormArgs& a, int64_t lo,
                                                                            int64_t hi, uint16_t* out) {
  for (int64_t r = lo; r < hi; ++r) {
    const float* x = a.x + r * a.c;
    const Moments m = row_moments16(x, a.c, a.eps);
    const __m512 mean = _mm512_set1_ps(m.mean), rstd = _mm512_set1_ps(m.rstd);
    for (int64_t i = 0; i < a.c; i += 16) {
      const __m256bh v = _mm512_cvtneps_pbh(norm16(a, x, i, mean, rstd));
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + r * a.c + i), reinterpret_cast<const __m256i&>(v));
    }
  }
}

bool has_avx512_bf16() {
  static const bool yes = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bf16");
  return yes;
}
#endif

}  // namespace

void layer_norm_rows_bf16(const NormArgs& a, int64_t lo, int64_t hi, uint16_t* out) {
#if defined(__x86_64__)
  if (has_avx512_bf16() && a.c % 16 == 0) return norm_rows16_bf16(a, lo, hi, out);
#endif
  thread_local std::vector<float> row;
  row.resize(static_cast<size_t>(a.c));
  for (int64_t r = lo; r < hi; ++r) {
    norm_row(a, a.x + r * a.c, row.data());
    to_bf16(row.data(), out + r * a.c, a.c);
  }
}

}  // namespace tulip::kernels
