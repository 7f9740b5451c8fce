#include "infer/kernels/activation.h"

namespace tulip::kernels {
namespace {

inline float gelu(float x) { return 0.5f * x * (1.0f + erf_approx(x * 0.70710678118654752f)); }

#if defined(__x86_64__)
// 8 lanes of gelu(): erf_approx with AVX2 + FMA.
__attribute__((target("avx2,fma"))) void gelu_avx2(float* x, int64_t n) {
  const __m256 sign = _mm256_set1_ps(-0.0f);
  int64_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m256 v = _mm256_loadu_ps(x + i);
    const __m256 u = _mm256_mul_ps(v, _mm256_set1_ps(0.70710678118654752f));
    const __m256 a = _mm256_andnot_ps(sign, u);
    const __m256 t = _mm256_div_ps(_mm256_set1_ps(1.0f), _mm256_fmadd_ps(a, _mm256_set1_ps(0.3275911f), _mm256_set1_ps(1.0f)));
    __m256 p = _mm256_fmadd_ps(_mm256_set1_ps(1.061405429f), t, _mm256_set1_ps(-1.453152027f));
    p = _mm256_fmadd_ps(p, t, _mm256_set1_ps(1.421413741f));
    p = _mm256_fmadd_ps(p, t, _mm256_set1_ps(-0.284496736f));
    p = _mm256_fmadd_ps(p, t, _mm256_set1_ps(0.254829592f));
    p = _mm256_mul_ps(p, t);
    const __m256 e = exp8_nonpositive(_mm256_sub_ps(_mm256_setzero_ps(), _mm256_mul_ps(a, a)));
    const __m256 erf_abs = _mm256_fnmadd_ps(p, e, _mm256_set1_ps(1.0f));
    const __m256 erf = _mm256_or_ps(erf_abs, _mm256_and_ps(sign, u));
    const __m256 half_x = _mm256_mul_ps(v, _mm256_set1_ps(0.5f));
    _mm256_storeu_ps(x + i, _mm256_fmadd_ps(half_x, erf, half_x));
  }
  for (; i < n; ++i) x[i] = gelu(x[i]);
}
#endif

}  // namespace

void gelu_inplace(float* x, int64_t n) {
#if defined(__x86_64__)
  static const bool avx2 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  if (avx2) return gelu_avx2(x, n);
#endif
  for (int64_t i = 0; i < n; ++i) x[i] = gelu(x[i]);
}

}  // namespace tulip::kernels
