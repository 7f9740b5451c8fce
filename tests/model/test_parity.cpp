// Parity with the reference: fixtures/parity/* were produced by the
// reference's own code (checkpoint, eval-mode forward, loss).
#include <gtest/gtest.h>

#include <fstream>

#include "lidar/npy.h"
#include "model/checkpoint.h"
#include "model/tulip.h"

using namespace tulip;

namespace {

std::string dir(const std::string& name) { return std::string(TULIP_FIXTURES) + "/parity/" + name; }

torch::Tensor load_npy(const std::string& path) {
  NpyArray a = read_npy(path);
  std::vector<int64_t> shape(a.shape.begin(), a.shape.end());
  return torch::from_blob(a.data.data(), shape, torch::kFloat32).clone();
}

nlohmann::ordered_json fixture_json(const std::string& name) {
  std::ifstream in(dir(name) + "/config.json");
  return nlohmann::ordered_json::parse(in);  // keeps the reference's key order
}

class Parity : public ::testing::TestWithParam<std::string> {};

TEST_P(Parity, StateDictNamesAndShapesMatchReference) {
  auto j = fixture_json(GetParam());
  TulipNet net(load_config(dir(GetParam()) + "/config.json"));
  auto sd = net->state_dict();
  ASSERT_EQ(sd.size(), j["state_dict"].size());
  size_t i = 0;
  for (auto& [key, shape] : j["state_dict"].items()) {
    EXPECT_EQ(sd[i].first, key) << "position " << i;  // same order as the reference
    std::vector<int64_t> want = shape.get<std::vector<int64_t>>();
    EXPECT_EQ(sd[i].second.sizes().vec(), want) << key;
    ++i;
  }
  for (auto& b : net->named_buffers()) {
    if (b.key().find("attn_mask") == std::string::npos) {
      EXPECT_TRUE(j["state_dict"].contains(b.key())) << b.key();
    }
  }
}

TEST_P(Parity, ForwardMatchesReferenceOutputAndLoss) {
  auto j = fixture_json(GetParam());
  TulipNet net = load_tulip(dir(GetParam()) + "/checkpoint.pth", dir(GetParam()) + "/config.json", torch::kCPU);
  torch::NoGradGuard no_grad;
  auto input = load_npy(dir(GetParam()) + "/input.npy");
  auto want = load_npy(dir(GetParam()) + "/output.npy");
  auto target = load_npy(dir(GetParam()) + "/target.npy");
  auto out = net->forward(input);
  ASSERT_EQ(out.sizes(), want.sizes());
  double diff = (out - want).abs().max().item<double>();
  EXPECT_LE(diff, 1e-4);
  double loss = mean_abs_error(out, target).item<double>();
  double ploss = pixel_loss(out, target, net->config().log_transform).item<double>();
  EXPECT_NEAR(loss, j["loss"].get<double>(), 1e-5 * j["loss"].get<double>());
  EXPECT_NEAR(ploss, j["pixel_loss"].get<double>(), 1e-5 * j["pixel_loss"].get<double>());
}

TEST_P(Parity, ArchitectureFromCheckpointArgsEqualsConfigJson) {
  Checkpoint ck = read_checkpoint(dir(GetParam()) + "/checkpoint.pth");
  ASSERT_TRUE(ck.config.has_value());
  EXPECT_EQ(ck.config_source, "args");
  EXPECT_EQ(config_to_json(*ck.config), config_to_json(load_config(dir(GetParam()) + "/config.json")));
}

INSTANTIATE_TEST_SUITE_P(Fixtures, Parity, ::testing::Values("tulip_plain", "tulip_small"));

}  // namespace
