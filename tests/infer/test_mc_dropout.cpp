// Monte-Carlo dropout: the accumulator, the plain-forward equivalence, real
// sampling through drop path and dropout, batching, the threshold rule.
#include <gtest/gtest.h>

#include "infer/mc_dropout.h"
#include "tests/infer/infer_test_util.h"
#include "util/error.h"

using namespace tulip;
using tulip::testing::tiny_config;

namespace {

// Small input on the kitti grid, in network space.
torch::Tensor input_for(const ModelConfig& c, uint64_t seed) {
  torch::manual_seed(seed);
  return torch::log1p(torch::rand({1, 1, c.img_size[0], c.img_size[1]}) * 0.5 + 0.05);
}

// The passes mc_dropout should run, recomputed here: same seed, calls of
// min(mc_batch, left) replicated inputs, stacked.
torch::Tensor reference_passes(TulipNet& net, const torch::Tensor& x, int n, int mc_batch, uint64_t seed) {
  torch::manual_seed(seed);
  net->set_mc_dropout(true);
  std::vector<torch::Tensor> out;
  for (int done = 0; done < n; done += mc_batch) {
    const int64_t k = std::min(mc_batch, n - done);
    torch::NoGradGuard ng;
    out.push_back(torch::expm1(net->forward(x.repeat({k, 1, 1, 1}))));
  }
  net->set_mc_dropout(false);
  return torch::cat(out, 0);
}

}  // namespace

TEST(McAccumulator, EqualsTorchStdWhateverTheBatching) {
  torch::manual_seed(3);
  auto x = torch::rand({10, 1, 4, 6}) * 10 + 100;  // an offset: cancellation would show
  auto mean = x.mean(0), std = x.std(0, /*unbiased=*/true);
  for (std::vector<int64_t> chunks : {std::vector<int64_t>{10}, {3, 3, 3, 1}, {1, 1, 1, 1, 1, 1, 1, 1, 1, 1}, {7, 3}}) {
    McAccumulator acc;
    int64_t at = 0;
    for (int64_t k : chunks) {
      acc.add(x.narrow(0, at, k));
      at += k;
    }
    EXPECT_EQ(acc.count(), 10);
    EXPECT_TRUE(torch::allclose(acc.mean(), mean, 1e-6, 1e-5));
    EXPECT_TRUE(torch::allclose(acc.sigma(), std, 1e-5, 1e-5)) << (acc.sigma() - std).abs().max().item<float>();
  }
  McAccumulator one;
  one.add(x.narrow(0, 0, 1));
  EXPECT_EQ(one.sigma().abs().max().item<float>(), 0.f);  // one pass: σ = 0, not NaN
}

TEST(McDropout, OnePassWithZeroRatesEqualsPlainForward) {
  const ModelConfig c = tiny_config({16, 1024}, {64, 1024}, /*drop_path=*/0.0, /*drop=*/0.0);
  TulipNet net = make_tulip(c, 11);
  net->eval();
  const auto x = input_for(c, 1);
  const auto plain = to_normalized(run_network(net, x), true);
  McResult r = mc_dropout(net, x, 1, 8);
  EXPECT_EQ(r.passes, 1);
  EXPECT_EQ(r.calls, 1);
  EXPECT_TRUE(torch::equal(r.mean, plain[0]));
  EXPECT_EQ(r.sigma.abs().max().item<float>(), 0.f);
  // Several passes of a model without any stochastic layer: σ = 0, every pixel kept.
  McResult r5 = mc_dropout(net, x, 5, 2);
  EXPECT_EQ(r5.calls, 3);
  // Batches of 2 and 1 round differently in BLAS: σ is zero up to float noise.
  EXPECT_LE(r5.sigma.abs().max().item<float>(), 1e-6f);
  EXPECT_TRUE(torch::allclose(r5.mean, plain[0], 1e-6, 1e-6));
  EXPECT_TRUE(torch::equal(mc_threshold(r5.mean, r5.sigma, 0.03), torch::where(r5.mean > 0, r5.mean, torch::zeros_like(r5.mean))));
}

TEST(McDropout, DropPathSamplesAndThresholdRemovesExactlyTheUncertainPixels) {
  const ModelConfig c = tiny_config({16, 1024}, {64, 1024}, /*drop_path=*/0.3, /*drop=*/0.0);
  TulipNet net = make_tulip(c, 12);
  net->eval();
  const auto x = input_for(c, 2);
  torch::manual_seed(99);
  McResult r = mc_dropout(net, x, 10, 3);
  EXPECT_EQ(r.passes, 10);
  EXPECT_EQ(r.calls, 4);  // 3 + 3 + 3 + 1
  EXPECT_FALSE(net->mc_dropout());  // the previous setting is restored
  EXPECT_TRUE(torch::isfinite(r.mean).all().item<bool>());
  EXPECT_GT(r.sigma.max().item<float>(), 1e-4f);  // drop path really samples

  // Same seed, same batching, computed by hand: mean and torch.std (N - 1).
  const auto passes = reference_passes(net, x, 10, 3, 99);
  ASSERT_EQ(passes.size(0), 10);
  const auto mean = passes.mean(0), std = passes.std(0, true);
  EXPECT_TRUE(torch::allclose(r.mean, mean, 1e-5, 1e-6)) << (r.mean - mean).abs().max().item<float>();
  EXPECT_TRUE(torch::allclose(r.sigma, std, 1e-4, 1e-6)) << (r.sigma - std).abs().max().item<float>();

  // λ at the median relative σ: about half the pixels go.
  const auto rel = (r.sigma / r.mean.abs().clamp_min(1e-12)).flatten();
  const double lambda = rel.median().item<double>();
  const auto kept = mc_threshold(r.mean, r.sigma, lambda);
  const auto drop = r.sigma >= r.mean * lambda;
  EXPECT_TRUE(torch::equal(kept.masked_select(drop), torch::zeros({drop.sum().item<int64_t>()})));
  EXPECT_TRUE(torch::equal(kept.masked_select(~drop), r.mean.masked_select(~drop)));
  const int64_t n_drop = drop.sum().item<int64_t>();
  EXPECT_GT(n_drop, 0);
  EXPECT_LT(n_drop, drop.numel());
  // The rule on the hand-computed statistics drops the same pixels, up to ties at the boundary.
  const auto drop_ref = std >= mean * lambda;
  EXPECT_LE((drop != drop_ref).sum().item<int64_t>(), drop.numel() / 1000);
}

TEST(McDropout, DropoutAloneSamplesToo) {
  const ModelConfig c = tiny_config({16, 1024}, {64, 1024}, /*drop_path=*/0.0, /*drop=*/0.2);
  TulipNet net = make_tulip(c, 13);
  net->eval();
  McResult r = mc_dropout(net, input_for(c, 3), 4, 4);
  EXPECT_EQ(r.calls, 1);
  EXPECT_GT(r.sigma.max().item<float>(), 1e-4f);
  // Outside MC, the same net is deterministic in eval mode.
  const auto x = input_for(c, 3);
  EXPECT_TRUE(torch::equal(run_network(net, x), run_network(net, x)));
}

TEST(McDropout, RejectsBadCounts) {
  const ModelConfig c = tiny_config();
  TulipNet net = make_tulip(c, 14);
  const auto x = input_for(c, 4);
  EXPECT_THROW(mc_dropout(net, x, 0, 8), UsageError);
  EXPECT_THROW(mc_dropout(net, x, 4, 0), UsageError);
}
