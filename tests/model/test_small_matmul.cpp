#include <gtest/gtest.h>

#include <ATen/autocast_mode.h>

#include "model/small_matmul.h"

using tulip::small_matmul;

namespace {

struct Grads {
  torch::Tensor out, ga, gb;
};

// Output and input gradients of f(a, b) against a fixed upstream gradient.
template <typename F>
Grads run(F f, const torch::Tensor& a0, const torch::Tensor& b0, const torch::Tensor& g) {
  auto a = a0.detach().clone().requires_grad_(), b = b0.detach().clone().requires_grad_();
  auto out = f(a, b);
  out.backward(g);
  return {out.detach(), a.grad(), b.grad()};
}

void expect_matches_matmul(const torch::Tensor& a, const torch::Tensor& b, const std::string& what) {
  auto g = torch::randn(torch::matmul(a, b).sizes());
  Grads ref = run([](auto x, auto y) { return torch::matmul(x, y); }, a, b, g);
  Grads got = run([](auto x, auto y) { return small_matmul(x, y); }, a, b, g);
  EXPECT_EQ(got.out.sizes(), ref.out.sizes()) << what;
  EXPECT_LT((got.out - ref.out).abs().max().item<double>(), 1e-4) << what;
  EXPECT_LT((got.ga - ref.ga).abs().max().item<double>(), 1e-4) << what;
  EXPECT_LT((got.gb - ref.gb).abs().max().item<double>(), 1e-4) << what;
}

}  // namespace

TEST(SmallMatmul, EqualsMatmulForwardAndBackwardOnAttentionShapes) {
  torch::manual_seed(3);
  // q k^T and attn v of a window of 16 tokens, head widths 8, 16, 32.
  for (int64_t d : {8, 16, 32}) {
    auto q = torch::randn({6, 2, 16, d}), k = torch::randn({6, 2, 16, d}), v = torch::randn({6, 2, 16, d});
    expect_matches_matmul(q, k.transpose(-2, -1), "q k^T, d=" + std::to_string(d));
    expect_matches_matmul(torch::softmax(torch::randn({6, 2, 16, 16}), -1), v, "attn v, d=" + std::to_string(d));
  }
}

TEST(SmallMatmul, HonoursStridesOddSizesAndThreeDims) {
  torch::manual_seed(4);
  // Slices of a permuted tensor, as the attention's q and k are: the kernel
  // sees non-contiguous leading dims and a transposed k.
  auto base = torch::randn({5, 16, 3, 2, 16});
  auto g = torch::randn({5, 2, 16, 16});
  torch::Tensor grads[2];
  for (int use_kernel = 0; use_kernel < 2; ++use_kernel) {
    auto leaf = base.clone().requires_grad_();
    auto qkv = leaf.permute({2, 0, 3, 1, 4});
    auto f = use_kernel ? small_matmul : [](const torch::Tensor& x, const torch::Tensor& y) { return torch::matmul(x, y); };
    f(qkv[0], qkv[1].transpose(-2, -1)).backward(g);
    grads[use_kernel] = leaf.grad();
  }
  EXPECT_LT((grads[0] - grads[1]).abs().max().item<double>(), 1e-4);
  expect_matches_matmul(torch::randn({7, 5, 9}), torch::randn({7, 9, 3}), "odd sizes");
  expect_matches_matmul(torch::randn({4, 1, 16}), torch::randn({4, 16, 16}), "one row");
  expect_matches_matmul(torch::randn({3, 16, 7}).transpose(1, 2), torch::randn({3, 16, 16}), "transposed a");
}

TEST(SmallMatmul, FallsBackWhereTheKernelDoesNotApply) {
  auto a = torch::randn({2, 100, 8}), b = torch::randn({2, 8, 100});  // a side over 64
  EXPECT_TRUE(torch::allclose(small_matmul(a, b), torch::matmul(a, b)));
  auto ad = torch::randn({2, 16, 16}, torch::kFloat64), bd = torch::randn({2, 16, 16}, torch::kFloat64);
  EXPECT_TRUE(torch::equal(small_matmul(ad, bd), torch::matmul(ad, bd)));
  EXPECT_THROW(small_matmul(torch::randn({2, 16, 8}), torch::randn({2, 16, 8})), c10::Error);
}

TEST(SmallMatmul, RowsThatStartAnywhereInMemory) {
  // Views one float into a buffer: the kernel's vector loads must not assume alignment.
  torch::manual_seed(5);
  for (int64_t n : {8, 16, 32}) {
    auto buf_a = torch::randn({4 * 16 * 16 + 3}), buf_b = torch::randn({4 * 16 * n + 3});
    auto a = buf_a.narrow(0, 3, 4 * 16 * 16).view({4, 16, 16});
    auto b = buf_b.narrow(0, 1, 4 * 16 * n).view({4, 16, n});
    EXPECT_LT((small_matmul(a, b) - torch::matmul(a, b)).abs().max().item<double>(), 1e-4) << "n=" << n;
  }
}

TEST(SmallMatmul, UnderCpuAutocastMultipliesBf16OperandsOfItsSizesInFp32) {
  torch::manual_seed(5);
  auto q = torch::randn({6, 2, 16, 8}), k = torch::randn({6, 2, 16, 8});
  auto big = torch::randn({2, 80, 8}), big_t = torch::randn({2, 8, 80});
  at::autocast::set_autocast_cpu_dtype(at::kBFloat16);
  at::autocast::set_cpu_enabled(true);
  const auto small = small_matmul(q.to(torch::kBFloat16), k.transpose(-2, -1));  // one bf16, one fp32 operand
  const auto large = small_matmul(big.to(torch::kBFloat16), big_t.to(torch::kBFloat16));
  at::autocast::set_cpu_enabled(false);
  EXPECT_EQ(small.scalar_type(), torch::kFloat32);
  const auto ref = torch::matmul(q.to(torch::kBFloat16).to(torch::kFloat32), k.transpose(-2, -1));
  EXPECT_LT((small - ref).abs().max().item<double>(), 1e-4);
  EXPECT_EQ(large.scalar_type(), torch::kBFloat16);  // over 64: autocast's own bf16 product
}
