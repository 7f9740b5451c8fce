// Matrix products of the fast inference engine, on raw row-major buffers
// (no LibTorch): fp32 sgemm, and bf16 products with fp32 accumulation.
#pragma once
#include <cstdint>
#include <memory>
#include <string>

namespace tulip::kernels {

// out (m x n) = x (m x k) @ w (k x n) + beta * out, float32.
void sgemm(int64_t m, int64_t n, int64_t k, const float* x, const float* w, float beta, float* out);

// Whether bf16 products run here (a build with oneDNN, a CPU with AVX-512),
// and whether natively (AVX512_BF16 or AMX; plain AVX-512 emulates them, slower than fp32).
bool bf16_supported();
bool bf16_native();
// The CPU instruction set oneDNN dispatches to, for reports ("avx512_core_bf16", ...).
std::string cpu_isa();

// float32 -> bfloat16 bits, rounded to nearest even; NaN stays NaN.
void to_bf16(const float* src, uint16_t* dst, int64_t n);
float bf16_to_float(uint16_t b);

// What a bf16 product does to its fp32 result before storing it:
// act(x @ W + bias), added to the output's old values when `accumulate`.
struct Bf16Epilogue {
  const float* bias = nullptr;  // n values, or null
  bool gelu = false;            // GELU, erf form, after the bias
  bool accumulate = false;      // fp32 outputs only
};

// How a weight's k x n values lie in memory: row-major k x n, or row-major
// n x k (torch's Linear layout, read transposed without a transposing copy).
enum class WeightLayout { k_by_n, n_by_k };

// A k x n weight matrix converted to bf16 once. multiply() rounds x to bf16
// and accumulates in fp32: out (m x n) = bf16(x) @ W + beta * out, beta 0 or 1.
// The bf16-input forms take x already rounded and apply the epilogue in
// the product's own pass (so a residual, bias or GELU costs no extra pass);
// a bf16 output is the fp32 result rounded to nearest even.
// Safe to call from several threads at once.
class Bf16Matrix {
 public:
  // UsageError when !bf16_supported().
  Bf16Matrix(const float* w, int64_t k, int64_t n, WeightLayout layout = WeightLayout::k_by_n);
  ~Bf16Matrix();
  Bf16Matrix(const Bf16Matrix&) = delete;
  Bf16Matrix& operator=(const Bf16Matrix&) = delete;

  void multiply(int64_t m, const float* x, float* out, float beta) const;
  void multiply(int64_t m, const uint16_t* x, float* out, const Bf16Epilogue& e) const;
  void multiply(int64_t m, const uint16_t* x, uint16_t* out, const Bf16Epilogue& e) const;
  int64_t rows() const { return k_; }
  int64_t cols() const { return n_; }

 private:
  struct Impl;
  void run(int64_t m, const uint16_t* x, void* out, bool bf16_out, const Bf16Epilogue& e) const;
  int64_t k_, n_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace tulip::kernels
