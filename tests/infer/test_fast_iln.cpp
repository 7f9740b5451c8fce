// FastIln (infer/fast_iln.h) against ILN's plain forward: random weights on
// several sizes, batches and output sizes, after the weights change, in bf16
// within a bound, and the plain path wherever the fast one does not apply.
#include <gtest/gtest.h>

#include "infer/fast_iln.h"
#include "infer/kernels/gemm.h"
#include "tests/infer/infer_test_util.h"
#include "util/error.h"

using namespace tulip;
using tulip::testing::max_diff;

namespace {

IlnConfig iln(Size2 low, Size2 high, int64_t features, int64_t heads, int64_t depth) {
  IlnConfig c;
  c.img_size = low;
  c.target_img_size = high;
  c.resblocks = 2;
  c.features = features;
  c.heads = heads;
  c.depth = depth;
  return c;
}

// Random weights with LayerNorms and biases away from their initial 1 and 0.
IlnNet random_iln(const IlnConfig& c, uint64_t seed) {
  torch::manual_seed(seed);
  IlnNet net(c);
  torch::NoGradGuard ng;
  for (auto& p : net->parameters()) p.add_(torch::randn_like(p) * 0.1);
  net->eval();
  return net;
}

}  // namespace

TEST(FastIln, EqualsThePlainForwardOnManyShapes) {
  torch::NoGradGuard ng;
  struct Case {
    IlnConfig cfg;
    int64_t batch;
  };
  for (const Case& k : {Case{iln({4, 16}, {16, 16}, 16, 4, 2), 1}, Case{iln({4, 32}, {16, 32}, 64, 8, 2), 3},
                        Case{iln({8, 24}, {32, 48}, 32, 8, 1), 2}, Case{iln({2, 8}, {8, 8}, 16, 2, 0), 1}}) {
    IlnNet net = random_iln(k.cfg, 7);
    FastIln fast(net);
    ASSERT_TRUE(fast.accelerated());
    EXPECT_EQ(fast.precision(), Precision::fp32);
    const auto x = torch::rand({k.batch, 1, k.cfg.img_size[0], k.cfg.img_size[1]});
    const auto want = net->forward(x);
    EXPECT_LT(max_diff(fast.forward(x), want), 2e-5) << size_text(k.cfg.img_size) << " batch " << k.batch;
  }
}

TEST(FastIln, FollowsTheOutputSizeAndRefreshedWeights) {
  torch::NoGradGuard ng;
  IlnNet net = random_iln(iln({4, 16}, {16, 16}, 16, 4, 2), 3);
  FastIln fast(net);
  const auto x = torch::rand({1, 1, 4, 16});
  net->set_output_size({32, 16});  // ILN at another scale
  EXPECT_LT(max_diff(fast.forward(x), net->forward(x)), 2e-5);
  for (auto& p : net->parameters()) p.mul_(0.5);
  EXPECT_GT(max_diff(fast.forward(x), net->forward(x)), 1e-4);  // a snapshot until refresh()
  fast.refresh();
  EXPECT_LT(max_diff(fast.forward(x), net->forward(x)), 2e-5);
}

TEST(FastIln, Bf16StaysNearFp32OrIsRefused) {
  torch::NoGradGuard ng;
  IlnNet net = random_iln(iln({4, 32}, {16, 32}, 64, 8, 2), 5);
  FastIln fast(net);
  const auto x = torch::rand({2, 1, 4, 32});
  const auto want = net->forward(x);
  if (!kernels::bf16_supported()) {
    EXPECT_THROW(fast.set_precision(Precision::bf16), UsageError);
    return;
  }
  fast.set_precision(Precision::bf16);
  EXPECT_EQ(fast.precision(), Precision::bf16);
  const double d = max_diff(fast.forward(x), want);
  EXPECT_GT(d, 0.0);                                    // it did run in bf16
  EXPECT_LT(d, 0.02 * want.abs().max().item<double>());  // outputs are weighted means of inputs in [0, 1]
}

TEST(FastIln, McDropoutOtherDtypesAndWrongShapesTakeThePlainRules) {
  torch::NoGradGuard ng;
  IlnNet net = random_iln(iln({4, 16}, {16, 16}, 16, 4, 2), 9);
  FastIln fast(net);
  const auto x = torch::rand({1, 1, 4, 16});
  net->set_mc_dropout(true);  // dropout samples: the plain path, same draws
  torch::manual_seed(11);
  const auto a = fast.forward(x);
  torch::manual_seed(11);
  const auto b = net->forward(x);
  EXPECT_EQ(max_diff(a, b), 0.0);
  net->set_mc_dropout(false);
  EXPECT_GT(max_diff(a, fast.forward(x)), 0.0);  // and without MC, no sampling
  net->to(torch::kDouble);
  EXPECT_FALSE(FastIln(net).accelerated());
  EXPECT_LT(max_diff(FastIln(net).forward(x.to(torch::kDouble)), net->forward(x.to(torch::kDouble))), 1e-12);
  net->to(torch::kFloat);
  EXPECT_THROW(fast.forward(torch::rand({1, 1, 5, 16})), UsageError);
}
