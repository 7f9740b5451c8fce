#include "model/small_matmul.h"

#include <ATen/Parallel.h>
#include <ATen/autocast_mode.h>

#include <atomic>
#include <vector>

namespace tulip {
namespace {

// C (m x N, contiguous) = A (m x k, strides sam, sak) @ B (k x N, contiguous),
// N = L lanes x V vectors, two rows of C at a time held in registers.
template <int L, int V>
inline void gemm_fixed(int64_t m, int64_t k, const float* __restrict a, int64_t sam, int64_t sak,
                       const float* __restrict b, float* __restrict c) {
  // Unaligned (GCC/Clang vector extension): B and C rows may start anywhere.
  // Declared here, not passed as a template argument, which would drop the
  // alignment attribute.
  typedef float Vec __attribute__((vector_size(sizeof(float) * L), aligned(4)));
  constexpr int N = L * V;
  for (int64_t i = 0; i < m; i += 2) {
    const bool pair = i + 1 < m;
    Vec acc0[V] = {}, acc1[V] = {};
    const float* a0 = a + i * sam;
    const float* a1 = pair ? a0 + sam : a0;
    for (int64_t p = 0; p < k; ++p) {
      const float x0 = a0[p * sak], x1 = a1[p * sak];
      const Vec* bp = reinterpret_cast<const Vec*>(b + p * N);
      for (int v = 0; v < V; ++v) {
        acc0[v] += x0 * bp[v];
        acc1[v] += x1 * bp[v];
      }
    }
    Vec* c0 = reinterpret_cast<Vec*>(c + i * N);
    for (int v = 0; v < V; ++v) c0[v] = acc0[v];
    if (pair) {
      Vec* c1 = reinterpret_cast<Vec*>(c + (i + 1) * N);
      for (int v = 0; v < V; ++v) c1[v] = acc1[v];
    }
  }
}

void gemm_any(int64_t m, int64_t n, int64_t k, const float* a, int64_t sam, int64_t sak, const float* b, float* c) {
  for (int64_t i = 0; i < m; ++i) {
    float* ci = c + i * n;
    for (int64_t j = 0; j < n; ++j) ci[j] = 0.f;
    for (int64_t p = 0; p < k; ++p) {
      const float x = a[i * sam + p * sak];
      for (int64_t j = 0; j < n; ++j) ci[j] += x * b[p * n + j];
    }
  }
}

// The AVX2 versions are compiled for AVX2+FMA and called only where the CPU
// has both; the build itself stays portable (other architectures use the
// 4-lane version, which GCC and Clang map to NEON on ARM).
#if defined(__x86_64__) || defined(__i386__)
__attribute__((target("avx2,fma"))) void gemm_avx2(int64_t m, int64_t n, int64_t k, const float* a, int64_t sam,
                                                   int64_t sak, const float* b, float* c) {
  if (n == 16) return gemm_fixed<8, 2>(m, k, a, sam, sak, b, c);
  if (n == 32) return gemm_fixed<8, 4>(m, k, a, sam, sak, b, c);
  if (n == 8) return gemm_fixed<8, 1>(m, k, a, sam, sak, b, c);
  gemm_any(m, n, k, a, sam, sak, b, c);
}
#endif

void gemm_4lane(int64_t m, int64_t n, int64_t k, const float* a, int64_t sam, int64_t sak, const float* b, float* c) {
  if (n == 16) return gemm_fixed<4, 4>(m, k, a, sam, sak, b, c);
  if (n == 32) return gemm_fixed<4, 8>(m, k, a, sam, sak, b, c);
  if (n == 8) return gemm_fixed<4, 2>(m, k, a, sam, sak, b, c);
  gemm_any(m, n, k, a, sam, sak, b, c);
}

using GemmFn = void (*)(int64_t, int64_t, int64_t, const float*, int64_t, int64_t, const float*, float*);
GemmFn pick_gemm() {
#if defined(__x86_64__) || defined(__i386__)
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) return gemm_avx2;
#endif
  return gemm_4lane;
}

// Leading (batch) sizes and strides of a 3-D or 4-D tensor as two dims.
struct Batch2 {
  int64_t n0, n1, s0, s1;
};
Batch2 batch_dims(const torch::Tensor& t) {
  if (t.dim() == 3) return {1, t.size(0), 0, t.stride(0)};
  return {t.size(0), t.size(1), t.stride(0), t.stride(1)};
}

// [..., m, k] @ [..., k, n] -> contiguous [..., m, n], no autograd.
torch::Tensor matmul_kernel(const torch::Tensor& a, const torch::Tensor& b) {
  static const GemmFn gemm = pick_gemm();
  const int64_t d = a.dim(), m = a.size(d - 2), k = a.size(d - 1), n = b.size(d - 1);
  std::vector<int64_t> shape(a.sizes().begin(), a.sizes().end());
  shape.back() = n;
  auto c = torch::empty(shape, a.options().memory_format(torch::MemoryFormat::Contiguous));
  const Batch2 ba = batch_dims(a), bb = batch_dims(b);
  const float* pa = a.data_ptr<float>();
  const float* pb = b.data_ptr<float>();
  float* pc = c.data_ptr<float>();
  const int64_t sam = a.stride(d - 2), sak = a.stride(d - 1), sbk = b.stride(d - 2), sbn = b.stride(d - 1);
  const bool b_rows = sbn == 1 && sbk == n;  // B's rows already contiguous
  const int64_t total = ba.n0 * ba.n1;
  at::parallel_for(0, total, 16, [&](int64_t begin, int64_t end) {
    std::vector<float> scratch(b_rows ? 0 : size_t(k * n));
    for (int64_t t = begin; t < end; ++t) {
      const int64_t i0 = t / ba.n1, i1 = t % ba.n1;
      const float* bt = pb + i0 * bb.s0 + i1 * bb.s1;
      if (!b_rows) {
        for (int64_t p = 0; p < k; ++p)
          for (int64_t j = 0; j < n; ++j) scratch[size_t(p * n + j)] = bt[p * sbk + j * sbn];
        bt = scratch.data();
      }
      gemm(m, n, k, pa + i0 * ba.s0 + i1 * ba.s1, sam, sak, bt, pc + t * m * n);
    }
  });
  return c;
}

struct SmallMatmul : torch::autograd::Function<SmallMatmul> {
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& a, const torch::Tensor& b) {
    ctx->save_for_backward({a, b});
    return matmul_kernel(a, b);
  }
  static torch::autograd::tensor_list backward(torch::autograd::AutogradContext* ctx,
                                               torch::autograd::tensor_list grads) {
    const auto saved = ctx->get_saved_variables();
    const torch::Tensor &a = saved[0], &b = saved[1], &g = grads[0];
    torch::Tensor ga, gb;
    if (ctx->needs_input_grad(0)) ga = matmul_kernel(g, b.transpose(-2, -1));  // dA = dC B^T
    if (ctx->needs_input_grad(1)) gb = matmul_kernel(a.transpose(-2, -1), g);  // dB = A^T dC
    return {ga, gb};
  }
};

// The kernel's shapes, any dtype.
bool shapes_apply(const torch::Tensor& a, const torch::Tensor& b) {
  if (a.dim() != b.dim() || (a.dim() != 3 && a.dim() != 4)) return false;
  const int64_t d = a.dim();
  for (int64_t i = 0; i < d - 2; ++i)
    if (a.size(i) != b.size(i)) return false;
  return a.size(d - 1) == b.size(d - 2) && a.size(d - 2) <= 64 && a.size(d - 1) <= 64 && b.size(d - 1) <= 64 &&
         a.numel() > 0 && b.numel() > 0;
}

bool applies(const torch::Tensor& a, const torch::Tensor& b) {
  return a.device().is_cpu() && b.device().is_cpu() && a.scalar_type() == torch::kFloat32 &&
         b.scalar_type() == torch::kFloat32 && shapes_apply(a, b);
}

std::atomic<bool> g_enabled{true};

// Under CPU autocast the products' operands arrive in bf16; they are small,
// so they run here in fp32 (and the softmax between them too) rather than
// as one bf16 GEMM call per matrix.
bool autocast_bf16(const torch::Tensor& a, const torch::Tensor& b) {
  return at::autocast::is_cpu_enabled() && a.device().is_cpu() && b.device().is_cpu() &&
         (a.scalar_type() == torch::kBFloat16 || b.scalar_type() == torch::kBFloat16);
}

}  // namespace

void set_small_matmul_enabled(bool on) { g_enabled = on; }

torch::Tensor small_matmul(const torch::Tensor& a, const torch::Tensor& b) {
  if (!g_enabled) return torch::matmul(a, b);
  if (autocast_bf16(a, b) && shapes_apply(a, b)) return SmallMatmul::apply(a.to(torch::kFloat32), b.to(torch::kFloat32));
  if (!applies(a, b)) return torch::matmul(a, b);
  return SmallMatmul::apply(a, b);
}

}  // namespace tulip
