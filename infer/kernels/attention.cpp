#include "infer/kernels/attention.h"

#if defined(__x86_64__)
#include <immintrin.h>
#define TULIP_X86 1
#endif

#include <algorithm>
#include <vector>

#include "infer/kernels/activation.h"
#include "util/simd.h"

namespace tulip::kernels {
namespace {


// The operands of (window, head) unit u: q/k/v rows (stride 3C), its bias,
// mask and dropout (null when absent) and its output rows (stride C).
struct AttnUnit {
  const float *q, *k, *v, *bias, *mask, *drop;
  float* out;
};
inline AttnUnit attn_unit(const AttnArgs& a, int64_t u) {
  const int64_t w = u / a.heads, h = u % a.heads, nn = a.n * a.n;
  const float* base = a.qkv + w * a.n * 3 * a.c;
  return {base + h * a.hd,
          base + a.c + h * a.hd,
          base + 2 * a.c + h * a.hd,
          a.bias + h * nn,
          a.mask ? a.mask + ((a.w0 + w) % a.nw) * nn : nullptr,
          a.drop ? a.drop + u * nn : nullptr,
          a.out + w * a.n * a.c + h * a.hd};
}

// Window attention for (window, head) units [lo, hi): softmax(q k^T + bias
// + mask) v, q already scaled. Compiled per instruction set (util/simd.h).
TULIP_CLONES
void attention_units(const AttnArgs& a, int64_t lo, int64_t hi) {
  const int64_t n = a.n, hd = a.hd, c3 = 3 * a.c;
  std::vector<float> kt(static_cast<size_t>(hd * n)), logits(static_cast<size_t>(n * n)), acc(static_cast<size_t>(hd));
  for (int64_t u = lo; u < hi; ++u) {
    const auto [q, k, v, bias, mask, drop, out] = attn_unit(a, u);
    for (int64_t j = 0; j < n; ++j)
      for (int64_t p = 0; p < hd; ++p) kt[p * n + j] = k[j * c3 + p];
    for (int64_t i = 0; i < n; ++i) {
      float* l = logits.data() + i * n;
      for (int64_t j = 0; j < n; ++j) l[j] = bias[i * n + j];
      if (mask)
        for (int64_t j = 0; j < n; ++j) l[j] += mask[i * n + j];
      const float* qi = q + i * c3;
      for (int64_t p = 0; p < hd; ++p) {
        const float qv = qi[p];
        const float* kp = kt.data() + p * n;
        for (int64_t j = 0; j < n; ++j) l[j] += qv * kp[j];
      }
      float m = l[0];
      for (int64_t j = 1; j < n; ++j) m = std::max(m, l[j]);
      for (int64_t j = 0; j < n; ++j) l[j] = exp_nonpositive(l[j] - m);
      float s = 0.f;
      for (int64_t j = 0; j < n; ++j) s += l[j];
      const float inv = 1.f / s;
      for (int64_t j = 0; j < n; ++j) l[j] *= inv;
      if (drop)
        for (int64_t j = 0; j < n; ++j) l[j] *= drop[i * n + j] * a.drop_scale;
      for (int64_t p = 0; p < hd; ++p) acc[p] = 0.f;
      for (int64_t j = 0; j < n; ++j) {
        const float aj = l[j];
        const float* vj = v + j * c3;
        for (int64_t p = 0; p < hd; ++p) acc[p] += aj * vj[p];
      }
      float* o = out + i * a.c;
      for (int64_t p = 0; p < hd; ++p) o[p] = acc[p];
    }
  }
}

#if TULIP_X86
__attribute__((target("avx2,fma"))) inline float hmax8(__m256 v) {
  __m128 m = _mm_max_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
  m = _mm_max_ps(m, _mm_movehl_ps(m, m));
  m = _mm_max_ss(m, _mm_shuffle_ps(m, m, 1));
  return _mm_cvtss_f32(m);
}
__attribute__((target("avx2,fma"))) inline float hsum8(__m256 v) {
  __m128 m = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
  m = _mm_add_ps(m, _mm_movehl_ps(m, m));
  m = _mm_add_ss(m, _mm_shuffle_ps(m, m, 1));
  return _mm_cvtss_f32(m);
}

// dst[r * ld_dst + c] = src[c * ld_src + r] for an 8 x 8 block.
__attribute__((target("avx2,fma"))) inline void transpose8x8(const float* src, int64_t ld_src, float* dst, int64_t ld_dst) {
  __m256 r0 = _mm256_loadu_ps(src), r1 = _mm256_loadu_ps(src + ld_src), r2 = _mm256_loadu_ps(src + 2 * ld_src),
         r3 = _mm256_loadu_ps(src + 3 * ld_src), r4 = _mm256_loadu_ps(src + 4 * ld_src),
         r5 = _mm256_loadu_ps(src + 5 * ld_src), r6 = _mm256_loadu_ps(src + 6 * ld_src),
         r7 = _mm256_loadu_ps(src + 7 * ld_src);
  __m256 t0 = _mm256_unpacklo_ps(r0, r1), t1 = _mm256_unpackhi_ps(r0, r1), t2 = _mm256_unpacklo_ps(r2, r3),
         t3 = _mm256_unpackhi_ps(r2, r3), t4 = _mm256_unpacklo_ps(r4, r5), t5 = _mm256_unpackhi_ps(r4, r5),
         t6 = _mm256_unpacklo_ps(r6, r7), t7 = _mm256_unpackhi_ps(r6, r7);
  r0 = _mm256_shuffle_ps(t0, t2, 0x44);
  r1 = _mm256_shuffle_ps(t0, t2, 0xEE);
  r2 = _mm256_shuffle_ps(t1, t3, 0x44);
  r3 = _mm256_shuffle_ps(t1, t3, 0xEE);
  r4 = _mm256_shuffle_ps(t4, t6, 0x44);
  r5 = _mm256_shuffle_ps(t4, t6, 0xEE);
  r6 = _mm256_shuffle_ps(t5, t7, 0x44);
  r7 = _mm256_shuffle_ps(t5, t7, 0xEE);
  _mm256_storeu_ps(dst, _mm256_permute2f128_ps(r0, r4, 0x20));
  _mm256_storeu_ps(dst + ld_dst, _mm256_permute2f128_ps(r1, r5, 0x20));
  _mm256_storeu_ps(dst + 2 * ld_dst, _mm256_permute2f128_ps(r2, r6, 0x20));
  _mm256_storeu_ps(dst + 3 * ld_dst, _mm256_permute2f128_ps(r3, r7, 0x20));
  _mm256_storeu_ps(dst + 4 * ld_dst, _mm256_permute2f128_ps(r0, r4, 0x31));
  _mm256_storeu_ps(dst + 5 * ld_dst, _mm256_permute2f128_ps(r1, r5, 0x31));
  _mm256_storeu_ps(dst + 6 * ld_dst, _mm256_permute2f128_ps(r2, r6, 0x31));
  _mm256_storeu_ps(dst + 7 * ld_dst, _mm256_permute2f128_ps(r3, r7, 0x31));
}

// Window attention for 16-token windows and 32-wide heads (every TULIP
// preset: 2x8 windows, C/heads = 32), AVX2 + FMA, scores in registers.
__attribute__((target("avx2,fma"))) void attention_units_16x32(const AttnArgs& a, int64_t lo, int64_t hi) {
  constexpr int N = 16, HD = 32;
  const int64_t c3 = 3 * a.c;
  alignas(32) float kt[HD * N];
  alignas(32) float p[N * N];
  for (int64_t u = lo; u < hi; ++u) {
    const auto [q, k, v, bias, mask, drop, out] = attn_unit(a, u);
    for (int j = 0; j < N; j += 8)
      for (int d = 0; d < HD; d += 8) transpose8x8(k + j * c3 + d, c3, kt + d * N + j, N);
    for (int i = 0; i < N; ++i) {
      __m256 s0 = _mm256_loadu_ps(bias + i * N), s1 = _mm256_loadu_ps(bias + i * N + 8);
      if (mask) {
        s0 = _mm256_add_ps(s0, _mm256_loadu_ps(mask + i * N));
        s1 = _mm256_add_ps(s1, _mm256_loadu_ps(mask + i * N + 8));
      }
      const float* qi = q + i * c3;
      for (int d = 0; d < HD; ++d) {
        const __m256 qv = _mm256_broadcast_ss(qi + d);
        s0 = _mm256_fmadd_ps(qv, _mm256_load_ps(kt + d * N), s0);
        s1 = _mm256_fmadd_ps(qv, _mm256_load_ps(kt + d * N + 8), s1);
      }
      const __m256 m = _mm256_set1_ps(hmax8(_mm256_max_ps(s0, s1)));
      s0 = exp8_nonpositive(_mm256_sub_ps(s0, m));
      s1 = exp8_nonpositive(_mm256_sub_ps(s1, m));
      __m256 inv = _mm256_set1_ps(1.f / hsum8(_mm256_add_ps(s0, s1)));
      s0 = _mm256_mul_ps(s0, inv);
      s1 = _mm256_mul_ps(s1, inv);
      if (drop) {
        const __m256 sc = _mm256_set1_ps(a.drop_scale);
        s0 = _mm256_mul_ps(s0, _mm256_mul_ps(_mm256_loadu_ps(drop + i * N), sc));
        s1 = _mm256_mul_ps(s1, _mm256_mul_ps(_mm256_loadu_ps(drop + i * N + 8), sc));
      }
      _mm256_store_ps(p + i * N, s0);
      _mm256_store_ps(p + i * N + 8, s1);
    }
    for (int i = 0; i < N; ++i) {
      __m256 o0 = _mm256_setzero_ps(), o1 = o0, o2 = o0, o3 = o0;
      for (int j = 0; j < N; ++j) {
        const __m256 pj = _mm256_broadcast_ss(p + i * N + j);
        const float* vj = v + j * c3;
        o0 = _mm256_fmadd_ps(pj, _mm256_loadu_ps(vj), o0);
        o1 = _mm256_fmadd_ps(pj, _mm256_loadu_ps(vj + 8), o1);
        o2 = _mm256_fmadd_ps(pj, _mm256_loadu_ps(vj + 16), o2);
        o3 = _mm256_fmadd_ps(pj, _mm256_loadu_ps(vj + 24), o3);
      }
      float* o = out + i * a.c;
      _mm256_storeu_ps(o, o0);
      _mm256_storeu_ps(o + 8, o1);
      _mm256_storeu_ps(o + 16, o2);
      _mm256_storeu_ps(o + 24, o3);
    }
  }
}

#endif  // TULIP_X86

// The same for 4 tokens of 8-wide heads (ILN's neighbours): fixed sizes, so
// every loop unrolls and no scratch is allocated.
TULIP_CLONES
void attention_units_4x8(const AttnArgs& a, int64_t lo, int64_t hi) {
  constexpr int N = 4, HD = 8;
  const int64_t c3 = 3 * a.c;
  for (int64_t u = lo; u < hi; ++u) {
    const auto [q, k, v, bias, mask, drop, out] = attn_unit(a, u);
    for (int i = 0; i < N; ++i) {
      float l[N];
      for (int j = 0; j < N; ++j) {
        float s = bias[i * N + j] + (mask ? mask[i * N + j] : 0.f);
        for (int p = 0; p < HD; ++p) s += q[i * c3 + p] * k[j * c3 + p];
        l[j] = s;
      }
      const float m = std::max(std::max(l[0], l[1]), std::max(l[2], l[3]));
      float sum = 0.f;
      for (int j = 0; j < N; ++j) sum += (l[j] = exp_nonpositive(l[j] - m));
      const float inv = 1.f / sum;
      for (int j = 0; j < N; ++j) l[j] *= drop ? inv * drop[i * N + j] * a.drop_scale : inv;
      float acc[HD] = {};
      for (int j = 0; j < N; ++j)
        for (int p = 0; p < HD; ++p) acc[p] += l[j] * v[j * c3 + p];
      for (int p = 0; p < HD; ++p) out[i * a.c + p] = acc[p];
    }
  }
}

}  // namespace

// The AVX2 kernel where it applies (x86 with AVX2 + FMA), the 4 x 8 one for
// ILN's shape, else the generic one.
void run_attention(const AttnArgs& a, int64_t lo, int64_t hi) {
#if TULIP_X86
  static const bool avx2 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  if (avx2 && a.n == 16 && a.hd == 32) return attention_units_16x32(a, lo, hi);
#endif
  if (a.n == 4 && a.hd == 8) return attention_units_4x8(a, lo, hi);
  attention_units(a, lo, hi);
}


}  // namespace tulip::kernels
