#include <gtest/gtest.h>

#include <ATen/autocast_mode.h>

#include <string>
#include <vector>

#include "model/networks.h"
#include "train/autocast.h"

using namespace tulip;

namespace {

struct LossAndGrads {
  double loss = 0;
  torch::Tensor grads;  // every parameter's gradient, flattened into one vector
};

LossAndGrads step(Network& net, const torch::Tensor& x, const torch::Tensor& y, bool autocast) {
  net->zero_grad();
  torch::Tensor loss;
  {
    AutocastScope scope(torch::kCPU, autocast);
    loss = net->training_loss(x, y);
  }
  loss.backward();
  std::vector<torch::Tensor> flat;
  for (auto& p : net->parameters()) {
    EXPECT_EQ(p.scalar_type(), torch::kFloat32);
    EXPECT_TRUE(p.grad().defined());
    EXPECT_EQ(p.grad().scalar_type(), torch::kFloat32);  // fp32 master weights get fp32 gradients
    flat.push_back(p.grad().flatten());
  }
  return {loss.item<double>(), torch::cat(flat)};
}

double cosine(const torch::Tensor& a, const torch::Tensor& b) {
  return (a * b).sum().item<double>() / (a.norm().item<double>() * b.norm().item<double>());
}

// A bf16 step against the fp32 step on the same weights and batch: the loss
// within 1%, the gradient pointing the same way, and bf16 really used.
void expect_close_to_fp32(const NetworkSpec& spec, const std::string& what) {
  Network net = make_network(spec, 5);
  net->eval();  // no dropout draws: both steps see the same network
  const Size2 in = net->input_size(), out = net->output_size();
  torch::manual_seed(6);
  auto x = torch::rand({2, 1, in[0], in[1]}), y = torch::rand({2, 1, out[0], out[1]});
  torch::manual_seed(7);  // ILN's loss draws its query pixels
  const LossAndGrads ref = step(net, x, y, false);
  torch::manual_seed(7);
  const LossAndGrads got = step(net, x, y, true);
  EXPECT_NEAR(got.loss, ref.loss, 0.01 * ref.loss) << what;
  EXPECT_NE(got.loss, ref.loss) << what << ": the autocast step ran in fp32";
  EXPECT_GT(cosine(got.grads, ref.grads), 0.99) << what;
  EXPECT_NEAR(got.grads.norm().item<double>(), ref.grads.norm().item<double>(), 0.05 * ref.grads.norm().item<double>())
      << what;
}

}  // namespace

TEST(Autocast, CpuBf16StepOfEachNetworkMatchesItsFp32Step) {
  ModelConfig tulip = preset("tulip_base", {16, 128}, {64, 128});
  tulip.embed_dim = 16;
  tulip.depths = {2, 2};
  tulip.num_heads = {2, 4};
  expect_close_to_fp32(tulip, "tulip");
  LidarSrConfig lidarsr;
  lidarsr.img_size = {16, 64};
  lidarsr.target_img_size = {64, 64};
  lidarsr.filters = 8;
  expect_close_to_fp32(lidarsr, "lidarsr");
  IlnConfig iln;
  iln.img_size = {16, 64};
  iln.target_img_size = {64, 64};
  iln.resblocks = 2;
  iln.features = 16;
  iln.heads = 2;
  iln.train_queries = 512;
  expect_close_to_fp32(iln, "iln");
}

TEST(Autocast, LayerNormTakesBf16BesideFp32WeightsAndNormalizesInFp32) {
  torch::manual_seed(8);
  torch::nn::LayerNorm ln(torch::nn::LayerNormOptions({32}));
  torch::nn::init::normal_(ln->weight);
  auto x = (torch::randn({64, 32}) * 50 + 1000).to(torch::kBFloat16);  // a large mean: bf16 statistics would drift
  torch::Tensor got;
  {
    AutocastScope scope(torch::kCPU, true);
    got = ln(x);
  }
  EXPECT_EQ(got.scalar_type(), torch::kFloat32);
  const torch::Tensor ref = ln(x.to(torch::kFloat32));
  EXPECT_LT((got - ref).abs().max().item<double>(), 1e-4);
  EXPECT_THROW(ln(x), c10::Error);  // outside autocast LibTorch's kernel refuses the mix, as the reason for the scope
}

TEST(Autocast, ScopeRestoresTheCallersStateAndDoesNothingWhenOff) {
  at::autocast::set_autocast_cpu_dtype(at::kBFloat16);
  {
    AutocastScope off(torch::kCPU, false);
    EXPECT_FALSE(at::autocast::is_cpu_enabled());
    torch::nn::Linear lin(4, 4);
    EXPECT_EQ(lin(torch::rand({2, 4})).scalar_type(), torch::kFloat32);
  }
  {
    AutocastScope on(torch::kCPU, true);
    EXPECT_TRUE(at::autocast::is_cpu_enabled());
    torch::nn::Linear lin(4, 4);
    EXPECT_EQ(lin(torch::rand({2, 4})).scalar_type(), torch::kBFloat16);
  }
  EXPECT_FALSE(at::autocast::is_cpu_enabled());
  EXPECT_FALSE(at::autocast::is_enabled());
}
