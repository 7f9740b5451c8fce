#include "infer/engine_ops.h"

#include <ATen/CPUGeneratorImpl.h>
#include <ATen/Parallel.h>

#include <mutex>

#include "infer/kernels/activation.h"
#include "infer/kernels/dropout.h"
#include "util/error.h"

namespace tulip {

using torch::Tensor;

// bf16 converts torch's N x K rows as they lie (oneDNN reads them
// transposed when it packs them): a transposing copy of fp32 weights was
// most of the time a large checkpoint took to load.
GemmWeight gemm_weight(const Tensor& w, bool bf16) {
  if (!bf16) return {w.t().clone(at::MemoryFormat::Contiguous), nullptr};  // never a view of w
  const Tensor nk = w.contiguous();
  return {Tensor(), std::make_shared<kernels::Bf16Matrix>(nk.data_ptr<float>(), nk.size(1), nk.size(0),
                                                          kernels::WeightLayout::n_by_k)};
}

void gemm_into(const Tensor& x, const GemmWeight& w, Tensor& out, float beta) {
  const auto xc = x.contiguous();
  const int64_t m = xc.size(0), k = xc.size(1);
  if (w.bf16)
    w.bf16->multiply(m, xc.data_ptr<float>(), out.data_ptr<float>(), beta);
  else
    kernels::sgemm(m, w.cols(), k, xc.data_ptr<float>(), w.f32.data_ptr<float>(), beta, out.data_ptr<float>());
}

Tensor linear(const Tensor& x, const GemmWeight& w, const Tensor& b) {
  const int64_t m = x.size(0), n = w.cols();
  Tensor out = b.defined() ? b.expand({m, n}).contiguous() : torch::empty({m, n}, x.options());
  gemm_into(x, w, out, b.defined() ? 1.0f : 0.0f);
  return out;
}

Tensor gelu_(Tensor x) {
  kernels::gelu_inplace(x.data_ptr<float>(), x.numel());
  return x;
}

Tensor dropout_(Tensor x, double p) {
  if (!(p > 0)) return x;
  if (!x.is_contiguous() && !x.is_contiguous(at::MemoryFormat::ChannelsLast))
    throw UsageError("dropout_ takes a contiguous tensor");
  uint64_t seed;
  {
    auto* gen = at::check_generator<at::CPUGeneratorImpl>(at::detail::getDefaultCPUGenerator());
    std::lock_guard<std::mutex> lock(gen->mutex_);
    seed = gen->random64();
  }
  const uint64_t threshold = kernels::keep_threshold(1.0 - p);
  const float scale = float(1.0 / (1.0 - p));
  const bool bf16 = x.scalar_type() == torch::kBFloat16;
  if (!bf16 && x.scalar_type() != torch::kFloat) throw UsageError("dropout_ takes float32 or bfloat16");
  void* data = x.data_ptr();
  at::parallel_for(0, x.numel(), 1 << 16, [&](int64_t lo, int64_t hi) {
    if (bf16) kernels::dropout_bf16(static_cast<uint16_t*>(data), lo, hi, seed, threshold, scale);
    else kernels::dropout_f32(static_cast<float*>(data), lo, hi, seed, threshold, scale);
  });
  return x;
}

}  // namespace tulip
