#include "infer/engine_ops.h"

#include "infer/kernels/activation.h"

namespace tulip {

using torch::Tensor;

GemmWeight gemm_weight(const Tensor& w, bool bf16) {
  GemmWeight g{w.t().contiguous(), nullptr};
  if (bf16) {
    g.bf16 = std::make_shared<kernels::Bf16Matrix>(g.f32.data_ptr<float>(), g.f32.size(0), g.f32.size(1));
    g.f32 = Tensor();  // the bf16 matrix has its own copy
  }
  return g;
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

}  // namespace tulip
