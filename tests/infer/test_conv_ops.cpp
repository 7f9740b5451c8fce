// The fast engines' planned convolutions (infer/conv_ops.h) against
// LibTorch's modules: batch norm folded, transposed convolutions as phases,
// large weights split, ILN's padding.
#include <gtest/gtest.h>

#include "infer/conv_ops.h"
#include "tests/infer/infer_test_util.h"
#include "util/error.h"

using namespace tulip;
using tulip::testing::max_diff;

namespace {

namespace nn = torch::nn;
constexpr auto kCl = at::MemoryFormat::ChannelsLast;

// Eval-mode batch norm with statistics and affine weights away from 0 and 1.
nn::BatchNorm2d random_bn(int64_t channels) {
  nn::BatchNorm2d bn(nn::BatchNorm2dOptions(channels).eps(1e-3));
  torch::NoGradGuard ng;
  bn->running_mean.uniform_(-0.5, 0.5);
  bn->running_var.uniform_(0.5, 2.0);
  bn->weight.uniform_(0.5, 1.5);
  bn->bias.uniform_(-0.3, 0.3);
  bn->eval();
  return bn;
}

}  // namespace

TEST(ConvOps, PlannedConvolutionWithBatchNormEqualsTheModules) {
  torch::NoGradGuard ng;
  torch::manual_seed(1);
  nn::Conv2d conv(nn::Conv2dOptions(5, 6, 3).padding(1));
  auto bn = random_bn(6);
  const auto x = torch::randn({2, 5, 7, 9});
  const auto y = run_conv(to_channels_last(x, torch::kFloat), plan_conv(conv, bn, torch::kFloat));
  EXPECT_TRUE(y.is_contiguous(kCl));
  EXPECT_LT(max_diff(y, bn(conv(x))), 1e-5);
  nn::Conv2d head(nn::Conv2dOptions(6, 1, 1));  // no batch norm, one output channel
  EXPECT_LT(max_diff(run_conv(to_channels_last(x.narrow(1, 0, 1).repeat({1, 6, 1, 1}), torch::kFloat),
                              plan_conv(head, nullptr, torch::kFloat)),
                     head(x.narrow(1, 0, 1).repeat({1, 6, 1, 1}))),
            1e-5);
}

TEST(ConvOps, TransposedConvolutionsEqualLibTorchsForBothStrides) {
  torch::NoGradGuard ng;
  torch::manual_seed(2);
  for (int64_t in : {1, 3})
    for (int64_t sw : {1, 2}) {
      nn::ConvTranspose2d conv(
          nn::ConvTranspose2dOptions(in, 4, 3).stride({2, sw}).padding(1).output_padding({1, sw - 1}));
      auto bn = random_bn(4);
      const auto x = torch::randn({2, in, 5, 7});
      const auto want = bn(conv(x));  // 2 x 4 x 10 x 7 sw
      const ConvPlan p = plan_transposed_conv(conv, bn, torch::kFloat);
      const auto y = run_conv(to_channels_last(x, torch::kFloat), p);
      EXPECT_TRUE(y.is_contiguous(kCl));
      EXPECT_LT(max_diff(y, want), 1e-5) << "in " << in << " stride (2, " << sw << ")";
    }
}

TEST(ConvOps, LargeWeightsAreSplitAlongTheirInputsAndGiveTheSameResult) {
  torch::NoGradGuard ng;
  torch::manual_seed(3);
  nn::Conv2d conv(nn::Conv2dOptions(1024, 1024, 3).padding(1));  // 9.4 M weights
  const auto x = torch::randn({1, 1024, 2, 4});
  const ConvPlan p = plan_conv(conv, nullptr, torch::kFloat);
  EXPECT_EQ(p.weight.size(), 2u);
  EXPECT_LT(max_diff(run_conv(to_channels_last(x, torch::kFloat), p), conv(x)), 1e-4);
}

TEST(ConvOps, PaddingReplicatesRowsAndWrapsColumnsInEitherDtype) {
  namespace F = nn::functional;
  torch::manual_seed(4);
  const auto x = torch::randn({2, 3, 4, 6});
  for (auto [ph, pw] : {std::pair<int64_t, int64_t>{1, 1}, {2, 3}}) {
    auto want = F::pad(x, F::PadFuncOptions({0, 0, ph, ph}).mode(torch::kReplicate));
    want = F::pad(want, F::PadFuncOptions({pw, pw, 0, 0}).mode(torch::kCircular));
    for (auto dtype : {torch::kFloat, torch::kBFloat16}) {
      const auto y = pad_replicate_rows_wrap_cols(to_channels_last(x, dtype), ph, pw);
      EXPECT_TRUE(y.is_contiguous(kCl));
      EXPECT_EQ(y.scalar_type(), dtype);
      EXPECT_EQ(max_diff(y, want.to(dtype)), 0.0) << ph << " x " << pw;
    }
  }
  EXPECT_THROW(pad_replicate_rows_wrap_cols(x, 5, 1), UsageError);
}

TEST(ConvOps, RefusesConvolutionsItDoesNotPlan) {
  nn::Conv2d strided(nn::Conv2dOptions(2, 2, 3).stride(2));
  EXPECT_THROW(plan_conv(strided, nullptr, torch::kFloat), UsageError);
  nn::Conv2d circular(nn::Conv2dOptions(2, 2, 3).padding(1).padding_mode(torch::kCircular));
  EXPECT_THROW(plan_conv(circular, nullptr, torch::kFloat), UsageError);
  nn::ConvTranspose2d wide(nn::ConvTranspose2dOptions(2, 2, 4).stride(2).padding(1));
  EXPECT_THROW(plan_transposed_conv(wide, nullptr, torch::kFloat), UsageError);
}

TEST(ConvOps, AConcatenationsPartsGoInSeparately) {
  torch::NoGradGuard ng;
  torch::manual_seed(5);
  nn::Conv2d conv(nn::Conv2dOptions(5, 4, 3).padding(1));
  auto bn = random_bn(4);
  const auto a = torch::randn({1, 2, 6, 8}), b = torch::randn({1, 3, 6, 8});
  const ConvPlan p = plan_conv(conv, bn, torch::kFloat, {2, 3});
  ASSERT_EQ(p.weight.size(), 2u);
  const auto y = run_conv({to_channels_last(a, torch::kFloat), to_channels_last(b, torch::kFloat)}, p);
  EXPECT_LT(max_diff(y, bn(conv(torch::cat({a, b}, 1)))), 1e-5);
  EXPECT_THROW(plan_conv(conv, bn, torch::kFloat, {2, 2}), UsageError);  // 4 of its 5 channels
  EXPECT_THROW(run_conv(std::vector<torch::Tensor>{to_channels_last(a, torch::kFloat)}, p), UsageError);  // one of two
}
