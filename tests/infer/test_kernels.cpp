// The fast engine's GEMM kernels (infer/kernels/gemm.h): bf16 rounding, and
// bf16 products against the exact product of the rounded operands.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <thread>
#include <vector>

#include "infer/engine_ops.h"
#include "infer/kernels/activation.h"
#include "infer/kernels/attention.h"
#include "infer/kernels/gemm.h"
#include "infer/kernels/norm.h"
#include "infer/mc_dropout.h"
#include "util/error.h"

using namespace tulip;
using namespace tulip::kernels;

namespace {

float bits_to_float(uint32_t u) {
  float f;
  std::memcpy(&f, &u, sizeof f);
  return f;
}

uint16_t one_bf16(float f) {
  uint16_t b;
  to_bf16(&f, &b, 1);
  return b;
}

std::vector<float> random_values(size_t n, uint32_t seed) {
  std::mt19937 g(seed);
  std::normal_distribution<float> d;
  std::vector<float> v(n);
  for (auto& x : v) x = d(g);
  return v;
}

// x (m x k) @ w (k x n) of the bf16-rounded operands, in double.
std::vector<double> rounded_product(const std::vector<float>& x, const std::vector<float>& w, int64_t m, int64_t k,
                                    int64_t n) {
  std::vector<uint16_t> xb(x.size()), wb(w.size());
  to_bf16(x.data(), xb.data(), int64_t(x.size()));
  to_bf16(w.data(), wb.data(), int64_t(w.size()));
  std::vector<double> out(size_t(m * n), 0.0);
  for (int64_t i = 0; i < m; ++i)
    for (int64_t p = 0; p < k; ++p) {
      const double a = bf16_to_float(xb[size_t(i * k + p)]);
      for (int64_t j = 0; j < n; ++j) out[size_t(i * n + j)] += a * bf16_to_float(wb[size_t(p * n + j)]);
    }
  return out;
}

// A k x n row-major matrix stored n x k (torch's Linear layout).
std::vector<float> transposed(const std::vector<float>& w, int64_t k, int64_t n) {
  std::vector<float> t(w.size());
  for (int64_t i = 0; i < k; ++i)
    for (int64_t j = 0; j < n; ++j) t[size_t(j * k + i)] = w[size_t(i * n + j)];
  return t;
}

// Where bf16 cannot run (no oneDNN, no AVX-512) a Bf16Matrix is refused
// with a UsageError: that is what those machines assert instead.
bool bf16_runs_here() {
  if (bf16_supported()) return true;
  const auto w = random_values(4, 1);
  EXPECT_THROW(Bf16Matrix(w.data(), 2, 2), UsageError);
  return false;
}

}  // namespace

TEST(Bf16, RoundsToNearestEven) {
  EXPECT_EQ(one_bf16(1.0f), 0x3f80);
  EXPECT_EQ(one_bf16(-2.0f), 0xc000);
  // 1 + 2^-8 lies halfway between 1 and 1 + 2^-7: ties go to the even mantissa (1).
  EXPECT_EQ(one_bf16(bits_to_float(0x3f808000u)), 0x3f80);
  // 1 + 3 * 2^-8 lies halfway between 1 + 2^-7 (odd) and 1 + 2^-6: up to the even one.
  EXPECT_EQ(one_bf16(bits_to_float(0x3f818000u)), 0x3f82);
  EXPECT_EQ(one_bf16(bits_to_float(0x3f808001u)), 0x3f81);  // just above halfway: up
  EXPECT_EQ(one_bf16(std::numeric_limits<float>::infinity()), 0x7f80);
  EXPECT_TRUE(std::isnan(bf16_to_float(one_bf16(std::nanf("")))));
  EXPECT_EQ(bf16_to_float(one_bf16(0.15625f)), 0.15625f);  // exactly representable
}

TEST(Bf16, LongArraysRoundLikeSingleValues) {
  // The vector path (16 at a time) and the tail agree with one-at-a-time rounding.
  auto v = random_values(1000 + 7, 3);
  v[5] = bits_to_float(0x3f808000u);
  v[21] = -std::numeric_limits<float>::infinity();
  std::vector<uint16_t> all(v.size());
  to_bf16(v.data(), all.data(), int64_t(v.size()));
  for (size_t i = 0; i < v.size(); ++i) ASSERT_EQ(all[i], one_bf16(v[i])) << i;
  for (size_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) continue;
    ASSERT_LE(std::abs(bf16_to_float(all[i]) - v[i]), std::abs(v[i]) * (1.0f / 256) + 1e-30f) << i;
  }
}

// The weights are rounded as to_bf16 rounds them (ties to even), in either
// layout: times the identity, the product gives them back exactly.
TEST(Bf16, WeightsRoundToNearestEvenInEitherLayout) {
  if (!bf16_runs_here()) return;
  const int64_t k = 32, n = 48;
  auto w = random_values(size_t(k * n), 7);
  w[0] = bits_to_float(0x3f808000u);   // tie: down to the even 1
  w[1] = bits_to_float(0x3f818000u);   // tie: up to the even 1 + 2^-6
  w[2] = bits_to_float(0x3f808001u);   // above halfway: up
  w[3] = -bits_to_float(0x3f818000u);
  std::vector<float> eye(size_t(k * k), 0.f);
  for (int64_t i = 0; i < k; ++i) eye[size_t(i * k + i)] = 1.f;
  const std::vector<float> wt = transposed(w, k, n);
  const Bf16Matrix plain(w.data(), k, n), n_by_k(wt.data(), k, n, WeightLayout::n_by_k);
  for (const Bf16Matrix* b : {&plain, &n_by_k}) {
    std::vector<float> out(w.size(), 0.f);
    b->multiply(k, eye.data(), out.data(), 0.f);
    for (size_t i = 0; i < w.size(); ++i) ASSERT_EQ(out[i], bf16_to_float(one_bf16(w[i]))) << i;
  }
}

TEST(Bf16, MatrixProductIsTheRoundedOperandsProductInFp32) {
  if (!bf16_runs_here()) return;
  struct Shape {
    int64_t m, k, n;
  };
  for (const Shape s : {Shape{1, 8, 3}, Shape{37, 96, 96}, Shape{512, 96, 288}, Shape{130, 384, 96}}) {
    auto x = random_values(size_t(s.m * s.k), 10), w = random_values(size_t(s.k * s.n), 11);
    Bf16Matrix b(w.data(), s.k, s.n);
    EXPECT_EQ(b.rows(), s.k);
    EXPECT_EQ(b.cols(), s.n);
    std::vector<float> out(size_t(s.m * s.n), 0.f), acc(out.size(), 1.5f);
    b.multiply(s.m, x.data(), out.data(), 0.f);
    b.multiply(s.m, x.data(), acc.data(), 1.f);
    // The same weights stored n x k (torch's layout) give the same product.
    const std::vector<float> wt = transposed(w, s.k, s.n);
    std::vector<float> out_t(out.size(), 0.f);
    Bf16Matrix bt(wt.data(), s.k, s.n, WeightLayout::n_by_k);
    bt.multiply(s.m, x.data(), out_t.data(), 0.f);
    ASSERT_EQ(out_t, out) << s.m << "x" << s.k << "x" << s.n;
    const auto want = rounded_product(x, w, s.m, s.k, s.n);
    for (size_t i = 0; i < out.size(); ++i) {
      // fp32 accumulation of k terms of size ~1.
      const double tol = 1e-5 * double(s.k);
      ASSERT_NEAR(out[i], want[i], tol) << s.m << "x" << s.k << "x" << s.n << " at " << i;
      ASSERT_NEAR(acc[i], want[i] + 1.5, tol) << "accumulate, at " << i;
    }
  }
}

// The bf16-input products apply bias, GELU and accumulation in their own
// pass, and round a bf16 output from the fp32 result.
TEST(Bf16, EpilogueAddsBiasAppliesGeluAccumulatesAndRoundsBf16Outputs) {
  if (!bf16_runs_here()) return;
  const int64_t m = 70, k = 96, n = 48;
  auto x = random_values(size_t(m * k), 40), w = random_values(size_t(k * n), 41), bias = random_values(size_t(n), 42);
  std::vector<uint16_t> xb(x.size());
  to_bf16(x.data(), xb.data(), int64_t(x.size()));
  const auto prod = rounded_product(x, w, m, k, n);
  Bf16Matrix b(w.data(), k, n);
  Bf16Epilogue plain, biased, gelu, acc;
  biased.bias = gelu.bias = acc.bias = bias.data();
  gelu.gelu = true;
  acc.accumulate = true;
  std::vector<float> o_plain(size_t(m * n)), o_bias(o_plain.size()), o_gelu(o_plain.size()), o_acc(o_plain.size(), 2.5f);
  std::vector<uint16_t> o16(o_plain.size());
  b.multiply(m, xb.data(), o_plain.data(), plain);
  b.multiply(m, xb.data(), o_bias.data(), biased);
  b.multiply(m, xb.data(), o_gelu.data(), gelu);
  b.multiply(m, xb.data(), o_acc.data(), acc);
  b.multiply(m, xb.data(), o16.data(), gelu);
  const double tol = 1e-5 * double(k);
  for (int64_t i = 0; i < m * n; ++i) {
    const double v = prod[size_t(i)] + bias[size_t(i % n)];
    const double g = 0.5 * v * (1.0 + std::erf(v / std::sqrt(2.0)));
    ASSERT_NEAR(o_plain[size_t(i)], prod[size_t(i)], tol) << i;
    ASSERT_NEAR(o_bias[size_t(i)], v, tol) << i;
    ASSERT_NEAR(o_gelu[size_t(i)], g, tol) << i;
    ASSERT_NEAR(o_acc[size_t(i)], v + 2.5, tol) << i;
    ASSERT_NEAR(bf16_to_float(o16[size_t(i)]), g, std::abs(g) / 256 + tol) << i;
  }
  EXPECT_THROW(b.multiply(m, xb.data(), o16.data(), acc), UsageError);  // accumulating into bf16
}

TEST(Bf16, ConcurrentProductsAgree) {
  if (!bf16_runs_here()) return;
  const int64_t m = 64, k = 96, n = 192;
  auto x = random_values(size_t(m * k), 20), w = random_values(size_t(k * n), 21);
  Bf16Matrix b(w.data(), k, n);
  std::vector<float> first(size_t(m * n));
  b.multiply(m, x.data(), first.data(), 0.f);
  std::vector<std::vector<float>> outs(4, std::vector<float>(first.size()));
  std::vector<std::thread> threads;
  for (auto& o : outs)
    threads.emplace_back([&, p = o.data()] {
      for (int r = 0; r < 20; ++r) b.multiply(m, x.data(), p, 0.f);
    });
  for (auto& t : threads) t.join();
  for (const auto& o : outs) EXPECT_EQ(o, first);
}

TEST(Sgemm, MatchesDoubleProductAndAccumulates) {
  const int64_t m = 33, k = 70, n = 41;
  auto x = random_values(size_t(m * k), 30), w = random_values(size_t(k * n), 31);
  std::vector<float> out(size_t(m * n), 2.f);
  sgemm(m, n, k, x.data(), w.data(), 1.f, out.data());
  for (int64_t i = 0; i < m; ++i)
    for (int64_t j = 0; j < n; ++j) {
      double want = 2.0;
      for (int64_t p = 0; p < k; ++p) want += double(x[size_t(i * k + p)]) * w[size_t(p * n + j)];
      ASSERT_NEAR(out[size_t(i * n + j)], want, 1e-4);
    }
}

TEST(Activation, GeluAndErfMatchTheLibrary) {
  std::vector<float> x;
  for (float v = -12.f; v <= 12.f; v += 0.0137f) x.push_back(v);
  x.push_back(0.f);
  std::vector<float> g = x;
  gelu_inplace(g.data(), int64_t(g.size()));
  for (size_t i = 0; i < x.size(); ++i) {
    ASSERT_NEAR(erf_approx(x[i]), std::erf(x[i]), 3e-7) << x[i];
    const double want = 0.5 * x[i] * (1.0 + std::erf(double(x[i]) / std::sqrt(2.0)));
    ASSERT_NEAR(g[i], want, 2e-7 * (1.0 + std::abs(x[i]))) << x[i];
  }
  for (float v : {-80.f, -20.f, -1.f, -0.001f, 0.f})
    ASSERT_NEAR(exp_nonpositive(v), std::exp(v), 2e-7f * std::exp(v) + 1e-38f) << v;
}

// LayerNorm rows against the formula in double: the vectorized widths
// (multiples of 16) and others, rounded to bf16, any row range.
TEST(Norm, LayerNormRowsMatchTheFormulaRoundedToBf16) {
  for (const int64_t c : {96, 48, 20, 7}) {
    const int64_t rows = 37;
    auto x = random_values(size_t(rows * c), 50), w = random_values(size_t(c), 51), b = random_values(size_t(c), 52);
    for (int64_t i = 0; i < rows * c; ++i) x[size_t(i)] = x[size_t(i)] * 3.0f + 5.0f;  // a mean far from 0
    const NormArgs a{x.data(), c, w.data(), b.data(), 1e-5f};
    std::vector<uint16_t> out16(x.size(), 0);
    layer_norm_rows_bf16(a, 0, 20, out16.data());
    layer_norm_rows_bf16(a, 20, rows, out16.data());
    for (int64_t r = 0; r < rows; ++r) {
      double mean = 0, var = 0;
      for (int64_t j = 0; j < c; ++j) mean += x[size_t(r * c + j)];
      mean /= double(c);
      for (int64_t j = 0; j < c; ++j) var += std::pow(x[size_t(r * c + j)] - mean, 2);
      var /= double(c);
      for (int64_t j = 0; j < c; ++j) {
        const size_t i = size_t(r * c + j);
        const double want = (x[i] - mean) / std::sqrt(var + 1e-5) * w[size_t(j)] + b[size_t(j)];
        ASSERT_NEAR(bf16_to_float(out16[i]), want, std::abs(want) / 256 + 1e-5) << "c " << c << " at " << i;
      }
    }
  }
}

// softmax(q k^T + bias + mask) (dropped, rescaled) v per (window, head), in double.
std::vector<double> naive_attention(const AttnArgs& a, int64_t windows) {
  std::vector<double> out(size_t(windows * a.n * a.c), 0.0);
  const int64_t c3 = 3 * a.c;
  for (int64_t w = 0; w < windows; ++w)
    for (int64_t h = 0; h < a.heads; ++h)
      for (int64_t i = 0; i < a.n; ++i) {
        std::vector<double> l(size_t(a.n));
        double m = -1e300;
        for (int64_t j = 0; j < a.n; ++j) {
          double v = a.bias[(h * a.n + i) * a.n + j];
          if (a.mask) v += a.mask[(((a.w0 + w) % a.nw) * a.n + i) * a.n + j];
          for (int64_t p = 0; p < a.hd; ++p)
            v += double(a.qkv[(w * a.n + i) * c3 + h * a.hd + p]) * a.qkv[(w * a.n + j) * c3 + a.c + h * a.hd + p];
          l[size_t(j)] = v;
          m = std::max(m, v);
        }
        double sum = 0;
        for (auto& v : l) sum += (v = std::exp(v - m));
        for (int64_t j = 0; j < a.n; ++j) {
          double p_ij = l[size_t(j)] / sum;
          if (a.drop) p_ij *= a.drop[((w * a.heads + h) * a.n + i) * a.n + j] * a.drop_scale;
          for (int64_t p = 0; p < a.hd; ++p)
            out[size_t((w * a.n + i) * a.c + h * a.hd + p)] +=
                p_ij * a.qkv[(w * a.n + j) * c3 + 2 * a.c + h * a.hd + p];
        }
      }
  return out;
}

TEST(Attention, EveryKernelMatchesTheFormula) {
  struct Shape {
    int64_t n, hd, heads;
  };
  // 16 x 32: the AVX2 kernel; 4 x 8: ILN's fixed-size one; 8 x 12: the generic one.
  for (const Shape sh : {Shape{16, 32, 3}, Shape{4, 8, 8}, Shape{8, 12, 2}}) {
    for (bool extras : {false, true}) {
      const int64_t windows = 5, nw = 3, c = sh.hd * sh.heads;
      auto qkv = random_values(size_t(windows * sh.n * 3 * c), 40), bias = random_values(size_t(sh.heads * sh.n * sh.n), 41);
      auto mask = random_values(size_t(nw * sh.n * sh.n), 42), drop = random_values(size_t(windows * sh.heads * sh.n * sh.n), 43);
      for (auto& v : mask) v = v > 0.5f ? -100.f : 0.f;
      for (auto& v : drop) v = v > -1.f ? 1.f : 0.f;
      std::vector<float> out(size_t(windows * sh.n * c));
      AttnArgs a{qkv.data(), bias.data(), extras ? mask.data() : nullptr, extras ? drop.data() : nullptr, 1.25f, out.data(),
                 sh.n, c, sh.heads, sh.hd, nw, 1};
      run_attention(a, 0, windows * sh.heads);
      const auto want = naive_attention(a, windows);
      for (size_t i = 0; i < out.size(); ++i)
        ASSERT_NEAR(out[i], want[i], 2e-5 * (1.0 + std::abs(want[i]))) << sh.n << "x" << sh.hd << " extras " << extras << " at " << i;
    }
  }
}

TEST(Dropout, DropsAtTheRateScalesTheRestAndRepeatsUnderASeed) {
  auto masked = [](torch::ScalarType dtype, uint64_t seed, int threads) {
    at::set_num_threads(threads);
    const SeededGenerator seeded(torch::kCPU, seed);
    return dropout_(torch::ones({1000, 1000}, torch::TensorOptions().dtype(dtype)), 0.25).to(torch::kFloat);
  };
  const int threads = at::get_num_threads();
  const auto a = masked(torch::kFloat, 5, 1);
  const double dropped = (a == 0).to(torch::kDouble).mean().item<double>();
  EXPECT_NEAR(dropped, 0.25, 0.003);  // 7 standard deviations of a 10^6-element mask
  EXPECT_EQ(((a != 0) & (a != float(1 / 0.75))).sum().item<int64_t>(), 0);  // kept ones scaled by 1 / (1 - p)
  EXPECT_TRUE(torch::equal(a, masked(torch::kFloat, 5, 2)));                // whatever the thread split
  EXPECT_FALSE(torch::equal(a, masked(torch::kFloat, 6, 2)));
  const auto b = masked(torch::kBFloat16, 5, 2);
  EXPECT_TRUE(torch::equal(a == 0, b == 0));  // the same mask in bf16
  at::set_num_threads(threads);
  auto x = torch::rand({7, 3});
  EXPECT_TRUE(torch::equal(dropout_(x.clone(), 0.0), x));
  EXPECT_THROW(dropout_(x.t(), 0.5), UsageError);
  EXPECT_THROW(dropout_(x.to(torch::kDouble), 0.5), UsageError);
}
