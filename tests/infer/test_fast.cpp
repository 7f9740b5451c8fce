// FastTulip (infer/fast_tulip.h) against the plain module-by-module path:
// the reference fixtures, random weights on many shapes and options, batch
// > 1, and Monte-Carlo mode (bit-identical RNG order where only DropPath
// samples; statistically where Dropout samples too).
#include <gtest/gtest.h>

#include <string>

#include "infer/fast_tulip.h"
#include "infer/kernels/gemm.h"
#include "lidar/npy.h"
#include "model/checkpoint.h"
#include "model/tulip.h"
#include "tests/infer/infer_test_util.h"
#include "util/error.h"

using namespace tulip;
using tulip::testing::max_diff;

namespace {

std::string fixture(const std::string& name) { return std::string(TULIP_FIXTURES) + "/parity/" + name; }

torch::Tensor load_npy(const std::string& path) {
  NpyArray a = read_npy(path);
  std::vector<int64_t> shape(a.shape.begin(), a.shape.end());
  return torch::from_blob(a.data.data(), shape, torch::kFloat32).clone();
}

// A small config with the reference's structure; the tests vary its options.
ModelConfig small(Size2 low = {8, 128}, Size2 high = {32, 128}) {
  ModelConfig c = preset("tulip_base", low, high);
  c.embed_dim = 12;
  c.depths = {2, 2, 2};
  c.num_heads = {1, 2, 3};
  return c;
}

// Random weights everywhere (init leaves biases 0 and norms 1/0, too kind a test).
TulipNet random_net(const ModelConfig& c, uint64_t seed) {
  TulipNet net = make_tulip(c, seed);
  torch::NoGradGuard g;
  for (auto& p : net->parameters()) p.add_(torch::randn_like(p) * 0.05);
  net->eval();
  return net;
}

torch::Tensor random_input(const ModelConfig& c, int64_t batch, uint64_t seed) {
  torch::manual_seed(seed);
  return torch::rand({batch, c.in_chans, c.img_size[0], c.img_size[1]});
}

void expect_fast_equals_plain(const ModelConfig& c, int64_t batch, uint64_t seed) {
  TulipNet net = random_net(c, seed);
  FastTulip fast(net);
  ASSERT_TRUE(fast.accelerated());
  auto x = random_input(c, batch, seed + 100);
  auto want = fast.forward_plain(x);
  auto got = fast.forward(x);
  ASSERT_EQ(got.sizes().vec(), (std::vector<int64_t>{batch, 1, c.target_img_size[0], c.target_img_size[1]}));
  EXPECT_LT(max_diff(got, want), 1e-4) << config_to_json(c).dump();
  EXPECT_GT(want.abs().max().item<double>(), 1e-3);  // not a trivially zero output
}

}  // namespace

class FastParity : public ::testing::TestWithParam<std::string> {};

TEST_P(FastParity, FastEqualsPlainAndReferenceOutput) {
  TulipNet net = load_tulip(fixture(GetParam()) + "/checkpoint.pth", fixture(GetParam()) + "/config.json", torch::kCPU);
  FastTulip fast(net);
  ASSERT_TRUE(fast.accelerated());
  auto input = load_npy(fixture(GetParam()) + "/input.npy");
  auto want = load_npy(fixture(GetParam()) + "/output.npy");
  auto plain = fast.forward_plain(input);
  auto got = fast.forward(input);
  EXPECT_LT(max_diff(got, plain), 1e-4);
  EXPECT_LT(max_diff(got, want.view_as(got)), 1e-4);
}

INSTANTIATE_TEST_SUITE_P(Fixtures, FastParity, ::testing::Values("tulip_plain", "tulip_small"));

TEST(FastTulip, ReferenceStructure) { expect_fast_equals_plain(small(), 1, 1); }

TEST(FastTulip, BatchOfThree) { expect_fast_equals_plain(small(), 3, 2); }

TEST(FastTulip, NoPixelShuffleHead) {
  auto c = small();
  c.pixel_shuffle = false;
  expect_fast_equals_plain(c, 2, 3);
}

TEST(FastTulip, PatchExpandingInsteadOfUnmerging) {
  auto c = small();
  c.patch_unmerging = false;
  expect_fast_equals_plain(c, 1, 4);
}

TEST(FastTulip, NoCircularPadding) {
  auto c = small();
  c.circular_padding = false;
  expect_fast_equals_plain(c, 1, 5);
}

TEST(FastTulip, AllOptionsOffNoQkvBias) {
  auto c = small();
  c.pixel_shuffle = c.patch_unmerging = c.circular_padding = c.qkv_bias = false;
  expect_fast_equals_plain(c, 2, 6);
}

TEST(FastTulip, NarrowStageFallbackWindow) {
  // Token grids 4x64, 2x32, 1x16: the last stage uses window 1x16, shift 0x8.
  auto c = small({4, 256}, {16, 256});
  ASSERT_EQ(c.stage_window(2), (Size2{1, 16}));
  expect_fast_equals_plain(c, 2, 7);
}

TEST(FastTulip, OddDepthsAndNonSquareHead) {
  // Depth 3 ends a stage in the plain window order, depth 1 after no shift;
  // head factors (4, 8).
  auto c = small({8, 128}, {32, 256});
  c.depths = {3, 1, 2};
  ASSERT_EQ(c.head_factors(), (Size2{4, 8}));
  expect_fast_equals_plain(c, 2, 8);
}

TEST(FastTulip, TwoInputChannelsAndTwoStages) {
  auto c = small({16, 64}, {64, 64});
  c.in_chans = 2;
  c.depths = {2, 2};
  c.num_heads = {2, 4};
  expect_fast_equals_plain(c, 1, 9);
}

TEST(FastTulip, WrongInputShapeIsAUsageError) {
  auto c = small();
  FastTulip fast(random_net(c, 10));
  EXPECT_THROW(fast.forward(torch::zeros({1, 1, 8, 64})), UsageError);
}

TEST(FastTulip, McWithAllRatesZeroEqualsEval) {
  auto c = small();
  c.drop_path_rate = c.drop_rate = c.attn_drop_rate = 0.0;
  FastTulip fast(random_net(c, 11));
  auto x = random_input(c, 2, 12);
  auto eval = fast.forward(x);
  fast.set_mc(true);
  EXPECT_LT(max_diff(fast.forward(x), eval), 1e-6);
  EXPECT_LT(max_diff(fast.forward_plain(x), eval), 1e-4);
}

TEST(FastTulip, McDropPathSamplesLikePlainWithTheSameSeed) {
  // Only DropPath samples: the fast path draws its per-sample masks in the
  // plain path's order, so a fixed seed gives the same passes.
  auto c = small();
  c.drop_path_rate = 0.5;
  FastTulip fast(random_net(c, 13));
  fast.set_mc(true);
  auto x = random_input(c, 1, 14).expand({8, -1, -1, -1}).contiguous();
  torch::manual_seed(77);
  auto want = fast.forward_plain(x);
  torch::manual_seed(77);
  auto got = fast.forward(x);
  EXPECT_LT(max_diff(got, want), 1e-4);
  // Samples of one batch differ (per-sample masks) and differ from eval.
  EXPECT_GT((got[0] - got[1]).abs().max().item<double>(), 1e-3);
  fast.set_mc(false);
  EXPECT_GT(max_diff(got, fast.forward(x)), 1e-3);
  EXPECT_FALSE(fast.net()->mc_dropout());  // forward_plain restored the net's flag
}

// tulip_base's head width (32 channels a head, 16-token windows): the
// vectorised attention kernel, with and without the shifted-window masks.
ModelConfig head32() {
  ModelConfig c = small({16, 256}, {64, 256});
  c.embed_dim = 32;
  c.num_heads = {1, 2, 4};
  return c;
}

TEST(FastTulip, HeadWidth32) { expect_fast_equals_plain(head32(), 2, 21); }

TEST(FastTulip, HeadWidth32WithAttentionDropoutInMc) {
  // Attention dropout samples inside the kernel: the mean of many passes
  // approaches the plain path's mean.
  auto c = head32();
  c.attn_drop_rate = 0.2;
  c.drop_path_rate = 0;
  FastTulip fast(random_net(c, 22));
  auto x = random_input(c, 1, 23).expand({8, -1, -1, -1}).contiguous();
  fast.set_mc(true);
  torch::manual_seed(9);
  std::vector<torch::Tensor> pf, pp;
  for (int i = 0; i < 6; ++i) {
    pf.push_back(fast.forward(x));
    pp.push_back(fast.forward_plain(x));
  }
  auto f = torch::cat(pf).to(torch::kDouble), p = torch::cat(pp).to(torch::kDouble);
  EXPECT_GT(f.std(0).mean().item<double>(), 1e-4);  // it samples
  const double ratio = (f.std(0).mean() / p.std(0).mean()).item<double>();
  EXPECT_GT(ratio, 0.8);
  EXPECT_LT(ratio, 1.25);
  EXPECT_LT((f.mean(0) - p.mean(0)).abs().mean().item<double>(), 0.2 * p.std(0).mean().item<double>());
}

TEST(FastTulip, McWithDropoutMatchesPlainStatistically) {
  // Dropout and attention dropout sample too: RNG order differs from the
  // plain path, so compare the distributions of 128 passes per pixel.
  auto c = small();
  c.drop_path_rate = 0.2;
  c.drop_rate = 0.1;
  c.attn_drop_rate = 0.1;
  FastTulip fast(random_net(c, 15));
  fast.set_mc(true);
  auto x = random_input(c, 1, 16).expand({8, -1, -1, -1}).contiguous();
  std::vector<torch::Tensor> pf, pp;
  torch::manual_seed(5);
  for (int i = 0; i < 16; ++i) {
    pf.push_back(fast.forward(x));
    pp.push_back(fast.forward_plain(x));
  }
  auto f = torch::cat(pf).to(torch::kDouble), p = torch::cat(pp).to(torch::kDouble);
  const double n = double(f.size(0));
  auto mf = f.mean(0), mp = p.mean(0), sf = f.std(0), sp = p.std(0);
  EXPECT_GT(sf.mean().item<double>(), 1e-3);  // it samples
  auto z = (mf - mp).abs() / ((sf.pow(2) + sp.pow(2)) / n).sqrt().clamp_min(1e-9);
  // |z| > 4 for more than 1% of pixels would be a different distribution.
  EXPECT_LT((z > 4).to(torch::kDouble).mean().item<double>(), 0.01);
  const double ratio = (sf.mean() / sp.mean()).item<double>();
  EXPECT_GT(ratio, 0.85);
  EXPECT_LT(ratio, 1.15);
}

// The engine keeps its own copy of every weight (kept as is, or planned
// for the GEMMs, in either precision) until refresh().
TEST(FastTulip, RefreshPicksUpNewWeights) {
  auto c = small();
  std::vector<Precision> precisions{Precision::fp32};
  if (kernels::bf16_supported()) precisions.push_back(Precision::bf16);
  for (const Precision p : precisions) {
    TulipNet net = random_net(c, 17);
    FastTulip fast(net, p);
    auto x = random_input(c, 1, 18);
    auto before = fast.forward(x);
    for (auto& item : net->named_parameters()) {
      const std::string& name = item.key();
      if (name != "norm_up.bias" && name.find("mlp.fc1.weight") == std::string::npos) continue;
      torch::NoGradGuard g;
      item.value().add_(0.5);
    }
    EXPECT_LT(max_diff(fast.forward(x), before), 1e-7);  // a snapshot
    fast.refresh();
    if (p == Precision::fp32) {
      EXPECT_LT(max_diff(fast.forward(x), fast.forward_plain(x)), 1e-4);
    }
    EXPECT_GT(max_diff(fast.forward(x), before), 1e-3);
  }
}

// bf16 GEMMs: close to fp32 (bf16 keeps 8 bits of mantissa), not equal to it
// (the bf16 path really ran), and fp32 again after switching back.
TEST(FastTulip, Bf16IsCloseToFp32AndSwitchesBack) {
  const ModelConfig c = small();
  TulipNet net = random_net(c, 31);
  FastTulip fast(net);
  EXPECT_EQ(fast.precision(), Precision::fp32);  // the default: parity with the plain path
  auto x = random_input(c, 2, 32);
  auto fp32 = fast.forward(x);
  if (!kernels::bf16_supported()) {
    EXPECT_THROW(fast.set_precision(Precision::bf16), UsageError);
    return;
  }
  fast.set_precision(Precision::bf16);
  EXPECT_EQ(fast.precision(), Precision::bf16);
  auto bf16 = fast.forward(x);
  const double scale = fp32.abs().max().item<double>();
  const double diff = max_diff(bf16, fp32);
  EXPECT_GT(diff, 0.0);
  EXPECT_LT(diff, 0.02 * scale);
  // A random network's errors compound through every layer: 0.4% here, where
  // the trained fixture network stays under 0.3% (the next test).
  EXPECT_LT((bf16 - fp32).abs().mean().item<double>(), 0.01 * fp32.abs().mean().item<double>());
  fast.set_precision(Precision::fp32);
  EXPECT_LT(max_diff(fast.forward(x), fast.forward_plain(x)), 1e-4);
}

// Built in bf16 at once (the weights read once): the same engine as switching later.
TEST(FastTulip, BuiltInBf16EqualsSwitchedToBf16) {
  const ModelConfig c = small();
  TulipNet net = random_net(c, 32);
  if (!kernels::bf16_supported()) {
    EXPECT_THROW(FastTulip(net, Precision::bf16), UsageError);
    return;
  }
  FastTulip built(net, Precision::bf16), switched(net);
  switched.set_precision(Precision::bf16);
  EXPECT_EQ(built.precision(), Precision::bf16);
  EXPECT_EQ(FastTulip(net, Precision::automatic).precision(), resolve_precision(Precision::automatic));
  auto x = random_input(c, 2, 33);
  EXPECT_TRUE(torch::equal(built.forward(x), switched.forward(x)));
}

TEST(FastTulip, Bf16ReferenceFixtureStaysWithinBf16Error) {
  const std::string dir = fixture("tulip_small");
  TulipNet net = load_tulip(dir + "/checkpoint.pth", dir + "/config.json", torch::kCPU);
  FastTulip fast(net);
  if (!kernels::bf16_supported()) {
    EXPECT_THROW(fast.set_precision(Precision::bf16), UsageError);
    return;
  }
  fast.set_precision(Precision::bf16);
  auto got = fast.forward(load_npy(dir + "/input.npy"));
  auto want = load_npy(dir + "/output.npy").view_as(got);
  EXPECT_LT((got - want).abs().mean().item<double>(), 0.003 * want.abs().mean().item<double>());
}

// Monte-Carlo passes in bf16 draw DropPath and attention dropout in the
// fp32 path's order: with one seed both give nearly the same passes, which
// differ across the batch and from the eval pass. tulip_base's head width,
// batch 8 and batch 1 (whose per-row DropPath scale is a broadcast view).
TEST(FastTulip, Bf16McSamplesLikeFp32WithTheSameSeed) {
  auto c = head32();
  c.drop_path_rate = 0.5;
  c.attn_drop_rate = 0.2;
  FastTulip fast(random_net(c, 33));
  if (!kernels::bf16_supported()) return;  // refused, as the tests above assert
  fast.set_mc(true);
  const auto one = random_input(c, 1, 34);
  for (const int64_t batch : {8, 1}) {
    auto x = one.expand({batch, -1, -1, -1}).contiguous();
    fast.set_precision(Precision::fp32);
    torch::manual_seed(78);
    auto fp32 = fast.forward(x);
    fast.set_precision(Precision::bf16);
    torch::manual_seed(78);
    auto bf16 = fast.forward(x);
    const double scale = fp32.abs().max().item<double>();
    EXPECT_GT(max_diff(bf16, fp32), 0.0) << batch;
    EXPECT_LT((bf16 - fp32).abs().mean().item<double>(), 0.01 * fp32.abs().mean().item<double>()) << batch;
    if (batch > 1) {
      EXPECT_GT((bf16[0] - bf16[1]).abs().max().item<double>(), 0.05 * scale);
    }
    fast.set_mc(false);
    EXPECT_GT(max_diff(bf16, fast.forward(x)), 0.05 * scale) << batch;
    fast.set_mc(true);
  }
}

TEST(FastTulip, PrecisionNamesAndAuto) {
  EXPECT_EQ(parse_precision("auto"), Precision::automatic);
  EXPECT_EQ(parse_precision("fp32"), Precision::fp32);
  EXPECT_EQ(parse_precision("bf16"), Precision::bf16);
  EXPECT_THROW(parse_precision("fp16"), UsageError);
  EXPECT_EQ(precision_name(Precision::bf16), "bf16");
  // auto: bf16 exactly where the CPU has it natively.
  const bool native = kernels::bf16_supported() && kernels::bf16_native();
  EXPECT_EQ(resolve_precision(Precision::automatic), native ? Precision::bf16 : Precision::fp32);
  EXPECT_EQ(resolve_precision(Precision::fp32), Precision::fp32);
}
