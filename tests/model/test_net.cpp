// Network construction: presets, size rules, general shapes, MC dropout, init.
#include <gtest/gtest.h>

#include <thread>

#include "model/tulip.h"
#include "util/error.h"

using namespace tulip;

namespace {

std::string usage_message(const ModelConfig& cfg) {
  try {
    TulipNet net(cfg);
  } catch (const UsageError& e) {
    return e.what();
  }
  return "";
}

TEST(Presets, ParameterCountsMatchSpec) {
  EXPECT_EQ(TulipNet(preset("tulip_base", {16, 1024}, {64, 1024}))->parameter_count(), 27149076);
  EXPECT_EQ(TulipNet(preset("tulip_large", {16, 1024}, {64, 1024}))->parameter_count(), 108621156);
  // Counts do not depend on the image size as long as the head factor is 4x4.
  EXPECT_EQ(TulipNet(preset("tulip_base", {32, 2048}, {128, 2048}))->parameter_count(), 27149076);
}

TEST(Presets, AblationsBuildAt16x1024AndRun) {
  torch::NoGradGuard no_grad;
  for (auto& name : preset_names()) {
    ModelConfig c = preset(name, {16, 1024}, {64, 1024});
    c.embed_dim = 12;  // shrink to keep the test fast; structure unchanged
    for (auto& h : c.num_heads) h = 1;
    TulipNet net(c);
    net->eval();
    auto out = net->forward(torch::rand({1, 1, 16, 1024}));
    EXPECT_EQ(out.sizes(), (std::vector<int64_t>{1, 1, 64, 1024})) << name;
  }
  EXPECT_EQ(preset("swin_unet", {16, 1024}, {64, 1024}).num_stages(), 3);
  EXPECT_THROW(preset("nope", {16, 1024}, {64, 1024}), UsageError);
}

TEST(SizeRules, InvalidWidthNamesRuleAndNearestSizes) {
  ModelConfig c = preset("tulip_base", {16, 1000}, {64, 1000});
  std::string msg = usage_message(c);
  EXPECT_NE(msg.find("divisible by 2^3"), std::string::npos) << msg;
  EXPECT_NE(msg.find("nearest img_size width that works: 768 or 1024"), std::string::npos) << msg;
}

TEST(SizeRules, InvalidHeightAndTarget) {
  std::string msg = usage_message(preset("tulip_base", {12, 1024}, {48, 1024}));
  EXPECT_NE(msg.find("divisible by 2^3"), std::string::npos) << msg;
  EXPECT_NE(msg.find("nearest img_size height that works: 8 or 16"), std::string::npos) << msg;
  msg = usage_message(preset("tulip_base", {16, 1024}, {60, 1024}));
  EXPECT_NE(msg.find("target_img_size height 60 must be a positive multiple of the stage-0 token height 16"),
            std::string::npos)
      << msg;
  EXPECT_NE(msg.find("48 or 64"), std::string::npos) << msg;
  ModelConfig c = preset("tulip_base", {16, 1024}, {64, 1024});
  c.swin_v2 = true;
  EXPECT_NE(usage_message(c).find("swin_v2"), std::string::npos);
  c = preset("tulip_base", {16, 1024}, {64, 1024});
  c.num_heads[1] = 5;
  EXPECT_NE(usage_message(c).find("divisible by num_heads[1]"), std::string::npos);
}

ModelConfig tiny(Size2 low, Size2 high) {
  ModelConfig c = preset("tulip_base", low, high);
  c.embed_dim = 8;
  c.num_heads = {1, 2, 2, 4};
  return c;
}

TEST(GeneralShapes, UpsamplingFactors) {
  torch::NoGradGuard no_grad;
  std::vector<std::pair<Size2, Size2>> cases = {
      {{32, 256}, {64, 256}}, {{16, 256}, {128, 256}}, {{16, 256}, {256, 256}}, {{16, 256}, {64, 512}}};
  for (bool ps : {true, false})
    for (auto& [low, high] : cases) {
      ModelConfig c = tiny(low, high);
      c.pixel_shuffle = c.patch_unmerging = c.circular_padding = ps;
      TulipNet net(c);
      net->eval();
      auto out = net->forward(torch::rand({2, 1, low[0], low[1]}));
      EXPECT_EQ(out.sizes(), (std::vector<int64_t>{2, 1, high[0], high[1]}));
    }
}

TEST(GeneralShapes, RectangularPixelShuffleEqualsPixelShuffleForSquare) {
  auto x = torch::rand({2, 3 * 16, 5, 7});
  auto tokens = x.permute({0, 2, 3, 1});  // channels last, as the network holds them
  EXPECT_TRUE(torch::equal(pixel_shuffle_tokens(tokens, 4, 4, true), torch::pixel_shuffle(x, 4)));
  EXPECT_TRUE(torch::equal(pixel_shuffle_tokens(tokens, 4, 4, false), torch::pixel_shuffle(x, 4).permute({0, 2, 3, 1})));
  auto y = pixel_shuffle_tokens(torch::arange(6).view({1, 1, 1, 6}).to(torch::kFloat), 3, 2, true);
  // channel c*rh*rw + i*rw + j -> (c, i, j)
  EXPECT_EQ(y.sizes(), (std::vector<int64_t>{1, 1, 3, 2}));
  EXPECT_EQ(y[0][0][2][1].item<float>(), 5.0f);
  EXPECT_EQ(y[0][0][1][0].item<float>(), 2.0f);
}

TEST(GeneralShapes, NarrowStageFallbackWindow) {
  ModelConfig c = tiny({16, 256}, {64, 256});
  c.depths = {2, 2, 2, 2, 2};
  c.num_heads = {1, 1, 2, 2, 4};  // stage 4 is 1 x 4 tokens... too narrow for 1 x 16
  EXPECT_NE(usage_message(c).find("1x16"), std::string::npos) << usage_message(c);
  c.img_size = {16, 1024};
  c.target_img_size = {64, 1024};
  EXPECT_EQ(c.stage_resolution(4), (Size2{1, 16}));
  EXPECT_EQ(c.stage_window(4), (Size2{1, 16}));
  EXPECT_EQ(c.stage_shift(4), (Size2{0, 8}));
  TulipNet net(c);
  net->eval();
  torch::NoGradGuard no_grad;
  EXPECT_EQ(net->forward(torch::rand({1, 1, 16, 1024})).sizes(), (std::vector<int64_t>{1, 1, 64, 1024}));
}

TEST(WindowAttention, RelativePositionIndexAndMask) {
  auto idx = relative_position_index({2, 8});
  EXPECT_EQ(idx.sizes(), (std::vector<int64_t>{16, 16}));
  // token 0 = (0,0), token 15 = (1,7): delta (-1,-7) -> 0*15 + 0; reverse (1,7) -> 2*15 + 14
  EXPECT_EQ(idx[0][15].item<int64_t>(), 0);
  EXPECT_EQ(idx[15][0].item<int64_t>(), 44);
  EXPECT_EQ(idx[3][3].item<int64_t>(), 1 * 15 + 7);
  auto mask = shifted_window_mask({4, 16}, {2, 8}, {1, 4});
  EXPECT_EQ(mask.sizes(), (std::vector<int64_t>{4, 16, 16}));
  EXPECT_EQ(mask[0].abs().sum().item<float>(), 0.0f);  // first window is one region
  EXPECT_EQ(mask[3][0][15].item<float>(), -100.0f);    // last window mixes four regions
  EXPECT_EQ(mask[3][0][1].item<float>(), 0.0f);
}

TEST(McDropout, SamplesOnlyWhenEnabled) {
  ModelConfig c = tiny({16, 256}, {64, 256});
  c.drop_rate = 0.2;
  c.drop_path_rate = 0.2;
  TulipNet net = make_tulip(c, 3);
  net->eval();
  torch::NoGradGuard no_grad;
  auto x = torch::rand({1, 1, 16, 256});
  EXPECT_TRUE(torch::equal(net->forward(x), net->forward(x)));
  net->set_mc_dropout(true);
  EXPECT_FALSE(net->is_training());
  EXPECT_FALSE(torch::equal(net->forward(x), net->forward(x)));
  net->set_mc_dropout(false);
  EXPECT_TRUE(torch::equal(net->forward(x), net->forward(x)));
}

TEST(Init, DeterministicForSeedAndSpecDistribution) {
  ModelConfig c = tiny({16, 256}, {64, 256});
  auto a = make_tulip(c, 7)->state_dict(), b = make_tulip(c, 7)->state_dict(), d = make_tulip(c, 8)->state_dict();
  bool same = true, differs = false;
  for (size_t i = 0; i < a.size(); ++i) {
    same = same && torch::equal(a[i].second, b[i].second);
    differs = differs || !torch::equal(a[i].second, d[i].second);
  }
  EXPECT_TRUE(same);
  EXPECT_TRUE(differs);
  TulipNet net = make_tulip(preset("tulip_base", {16, 1024}, {64, 1024}), 1);
  auto w = net->layers[3]->as<SwinStageImpl>()->blocks[0]->as<SwinBlockImpl>()->mlp->fc1->weight;
  EXPECT_NEAR(w.std().item<double>(), 0.02, 0.002);
  EXPECT_LE(w.abs().max().item<double>(), 2.0);
  EXPECT_EQ(net->layers[0]->as<SwinStageImpl>()->blocks[0]->as<SwinBlockImpl>()->mlp->fc1->bias.abs().sum().item<double>(), 0.0);
}

TEST(Init, SkippedOnlyWhileTheGuardLivesOnThisThread) {
  auto t = torch::full({4096}, 5.0f);
  {
    const SkipWeightInit skip;
    {
      const SkipWeightInit nested;
    }
    trunc_normal_(t, 0.02);  // still skipped after the nested guard ends
    EXPECT_TRUE(torch::equal(t, torch::full({4096}, 5.0f)));
    std::thread([&] {
      trunc_normal_(t, 0.02);  // another thread draws
    }).join();
    EXPECT_LT(t.abs().max().item<double>(), 1.0);
    t.fill_(5.0f);
  }
  trunc_normal_(t, 0.02);
  EXPECT_NEAR(t.std().item<double>(), 0.02, 0.003);
}

// tulip's Linear stands in for torch's: the same parameters, names and
// draws (seeded trainings are unchanged); under the guard it draws nothing.
TEST(Init, LinearDrawsAsTorchsAndNothingUnderTheGuard) {
  for (bool bias : {true, false}) {
    const auto o = torch::nn::LinearOptions(5, 7).bias(bias);
    torch::manual_seed(3);
    torch::nn::Linear theirs(o);
    const auto after_theirs = torch::rand({4});
    torch::manual_seed(3);
    Linear ours(o);
    EXPECT_TRUE(torch::equal(torch::rand({4}), after_theirs));
    const auto a = theirs->named_parameters(), b = ours->named_parameters();
    ASSERT_EQ(a.size(), b.size());
    for (size_t i = 0; i < a.size(); ++i) {
      EXPECT_EQ(a[i].key(), b[i].key());
      EXPECT_TRUE(torch::equal(a[i].value(), b[i].value())) << a[i].key();
    }
    auto x = torch::rand({2, 5});
    EXPECT_TRUE(torch::equal(theirs(x), ours(x)));
  }
  torch::manual_seed(4);
  const auto first = torch::rand({4});
  torch::manual_seed(4);
  {
    const SkipWeightInit skip;
    Linear skipped(5, 7);
    EXPECT_EQ(skipped->weight.sizes(), (std::vector<int64_t>{7, 5}));
  }
  EXPECT_TRUE(torch::equal(torch::rand({4}), first));
}

TEST(Loss, L1AndPixelLoss) {
  auto p = torch::tensor({0.0f, 1.0f}), t = torch::tensor({1.0f, 1.0f});
  EXPECT_FLOAT_EQ(mean_abs_error(p, t).item<float>(), 0.5f);
  EXPECT_FLOAT_EQ(pixel_loss(p, t, false).item<float>(), 0.5f);
  EXPECT_NEAR(pixel_loss(p, t, true).item<float>(), (std::exp(1.0) - 1.0) / 2, 1e-6);
}

TEST(Forward, WrongInputShapeIsUsageError) {
  TulipNet net(tiny({16, 256}, {64, 256}));
  EXPECT_THROW(net->forward(torch::rand({1, 1, 16, 128})), UsageError);
}

}  // namespace
