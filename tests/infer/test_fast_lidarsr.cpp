// FastLidarSr (infer/fast_lidarsr.h) against LiDAR-SR's plain forward: random
// weights and batch-norm statistics, two upsampling factors and batches, MC
// dropout, bf16 within a bound, and the plain path where the fast one does not apply.
#include <gtest/gtest.h>

#include "infer/fast_lidarsr.h"
#include "infer/kernels/gemm.h"
#include "infer/mc_dropout.h"
#include "tests/infer/infer_test_util.h"
#include "util/error.h"

using namespace tulip;
using tulip::testing::max_diff;

namespace {

LidarSrConfig lidarsr(Size2 low, Size2 high, int64_t filters, double dropout = 0.25) {
  LidarSrConfig c;
  c.img_size = low;
  c.target_img_size = high;
  c.filters = filters;
  c.dropout = dropout;
  return c;
}

// Random weights, batch norms whose statistics and affine weights are not 0
// and 1, outputs mostly positive.
LidarSrNet random_lidarsr(const LidarSrConfig& c, uint64_t seed) {
  torch::manual_seed(seed);
  LidarSrNet net(c);
  torch::NoGradGuard ng;
  for (auto& b : net->named_buffers()) {
    if (b.key().find("running_mean") != std::string::npos) b.value().uniform_(-0.1, 0.1);
    if (b.key().find("running_var") != std::string::npos) b.value().uniform_(0.5, 2.0);
  }
  for (auto& p : net->named_parameters())
    if (p.key().find("bn") != std::string::npos) p.value().uniform_(0.5, 1.5);
  net->head->bias.fill_(1.0);  // most outputs above the final ReLU's 0
  net->eval();
  return net;
}

}  // namespace

TEST(FastLidarSr, EqualsThePlainForwardForBothFactorsAndBatches) {
  torch::NoGradGuard ng;
  struct Case {
    LidarSrConfig cfg;
    int64_t batch;
  };
  for (const Case& k : {Case{lidarsr({16, 32}, {64, 32}, 4), 1}, Case{lidarsr({8, 48}, {16, 48}, 8), 2}}) {
    LidarSrNet net = random_lidarsr(k.cfg, 7);
    FastLidarSr fast(net);
    ASSERT_TRUE(fast.accelerated());
    EXPECT_EQ(fast.precision(), Precision::fp32);
    const auto x = torch::rand({k.batch, 1, k.cfg.img_size[0], k.cfg.img_size[1]});
    const auto want = net->forward(x);
    ASSERT_GT(want.abs().max().item<double>(), 0.1);  // not all clipped by the final ReLU
    const auto got = fast.forward(x);
    EXPECT_TRUE(got.is_contiguous());
    EXPECT_LT(max_diff(got, want), 2e-5 * std::max(1.0, want.abs().max().item<double>()))
        << size_text(k.cfg.img_size) << " batch " << k.batch;
  }
}

TEST(FastLidarSr, RefreshedWeightsAndBf16) {
  torch::NoGradGuard ng;
  LidarSrNet net = random_lidarsr(lidarsr({16, 32}, {64, 32}, 4), 3);
  FastLidarSr fast(net);
  const auto x = torch::rand({1, 1, 16, 32});
  for (auto& p : net->parameters()) p.mul_(1.1);
  EXPECT_GT(max_diff(fast.forward(x), net->forward(x)), 1e-4);  // a snapshot until refresh()
  fast.refresh();
  const auto want = net->forward(x);
  EXPECT_LT(max_diff(fast.forward(x), want), 2e-5 * std::max(1.0, want.abs().max().item<double>()));
  if (!kernels::bf16_supported()) {
    EXPECT_THROW(fast.set_precision(Precision::bf16), UsageError);
    return;
  }
  fast.set_precision(Precision::bf16);
  EXPECT_EQ(fast.precision(), Precision::bf16);
  const double d = max_diff(fast.forward(x), want);
  EXPECT_GT(d, 0.0);                                    // it did run in bf16
  EXPECT_LT(d, 0.05 * want.abs().max().item<double>());  // 8 mantissa bits through 20 layers
}

TEST(FastLidarSr, McDropoutSamplesAndIsReproducibleUnderASeed) {
  torch::NoGradGuard ng;
  LidarSrNet net = random_lidarsr(lidarsr({16, 32}, {64, 32}, 4), 5);
  FastLidarSr fast(net);
  const auto x = torch::rand({1, 1, 16, 32});
  const auto plain = fast.forward(x);
  net->set_mc_dropout(true);
  const auto a = fast.forward(x), b = fast.forward(x);
  EXPECT_GT(max_diff(a, b), 0.0);
  EXPECT_GT(max_diff(a, plain), 0.0);
  auto run = [&] {
    const SeededGenerator seeded(torch::kCPU, 42);
    return mc_dropout(fast, x, 6, 4);
  };
  const McResult m1 = run(), m2 = run();
  EXPECT_EQ(m1.passes, 6);
  EXPECT_EQ(m1.calls, 2);
  EXPECT_EQ(max_diff(m1.mean, m2.mean), 0.0);
  EXPECT_GT(m1.sigma.max().item<double>(), 0.0);
  EXPECT_TRUE(net->mc_dropout());  // mc_dropout restores the setting it found
  // No dropout rate: MC passes are the plain forward.
  LidarSrNet none = random_lidarsr(lidarsr({16, 32}, {64, 32}, 4, 0.0), 5);
  none->set_mc_dropout(true);
  EXPECT_LT(max_diff(FastLidarSr(none).forward(x), none->forward(x)), 2e-5 * std::max(1.0, plain.abs().max().item<double>()));
}

TEST(FastLidarSr, TrainingModeOtherDtypesAndWrongShapesTakeThePlainRules) {
  torch::NoGradGuard ng;
  LidarSrNet net = random_lidarsr(lidarsr({16, 32}, {64, 32}, 4), 9);
  FastLidarSr fast(net);
  const auto x = torch::rand({2, 1, 16, 32});
  net->train();  // batch statistics and dropout: the plain network, same draws
  torch::manual_seed(11);
  const auto a = fast.forward(x);
  torch::manual_seed(11);
  EXPECT_EQ(max_diff(a, net->forward(x)), 0.0);
  net->eval();
  net->to(torch::kDouble);
  EXPECT_FALSE(FastLidarSr(net).accelerated());
  EXPECT_LT(max_diff(FastLidarSr(net).forward(x.to(torch::kDouble)), net->forward(x.to(torch::kDouble))), 1e-12);
  net->to(torch::kFloat);
  EXPECT_THROW(fast.forward(torch::rand({1, 1, 8, 32})), UsageError);
}
