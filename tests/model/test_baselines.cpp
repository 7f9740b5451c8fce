// The paper's baselines as networks: LiDAR-SR and ILN sizes, shapes, size
// rules, MC dropout, ILN's neighbour geometry and any-scale queries, and
// checkpoints of every kind.
#include <gtest/gtest.h>

#include <filesystem>

#include "model/checkpoint.h"
#include "model/networks.h"
#include "util/error.h"
#include "tests/support/scratch.h"

using namespace tulip;
namespace fs = std::filesystem;

namespace {

LidarSrConfig small_lidarsr() {
  LidarSrConfig c;
  c.img_size = {4, 32};
  c.target_img_size = {16, 32};
  c.filters = 4;
  return c;
}

IlnConfig small_iln() {
  IlnConfig c;
  c.img_size = {4, 16};
  c.target_img_size = {16, 16};
  c.resblocks = 2;
  c.features = 16;
  c.heads = 4;
  return c;
}

TEST(LidarSr, ParameterCountIsThePapers) {
  // The paper's Table 9: 34.6 M (Keras' count: convolutions with biases, batch-norm scale and shift).
  EXPECT_EQ(LidarSrNet(LidarSrConfig{})->parameter_count(), 34600001);
}

TEST(LidarSr, UpsamplesRowsByPowersOfTwo) {
  torch::NoGradGuard ng;
  for (int64_t factor : {2, 4, 8}) {
    LidarSrConfig c = small_lidarsr();
    c.img_size = {32 / factor, 32};
    c.target_img_size = {32, 32};
    LidarSrNet net(c);
    net->eval();
    EXPECT_EQ(int64_t(net->rows_up->size()), int64_t(std::log2(factor)));
    auto y = net->forward(torch::rand({2, 1, 32 / factor, 32}));
    EXPECT_EQ(y.sizes(), (std::vector<int64_t>{2, 1, 32, 32}));
    EXPECT_GE(y.min().item<float>(), 0.f);  // the ReLU head: no negative range
  }
}

TEST(LidarSr, SizeRulesNameTheProblem) {
  auto message = [](LidarSrConfig c) {
    try {
      c.validate();
    } catch (const UsageError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  LidarSrConfig c = small_lidarsr();
  c.target_img_size = {12, 32};
  EXPECT_NE(message(c).find("power of two"), std::string::npos);
  c = small_lidarsr();
  c.target_img_size = {16, 48};
  EXPECT_NE(message(c).find("keeps the width"), std::string::npos);
  c = small_lidarsr();
  c.img_size = {4, 40};
  c.target_img_size = {16, 40};
  EXPECT_NE(message(c).find("divisible by 16"), std::string::npos);
  EXPECT_EQ(message(small_lidarsr()), "");
}

TEST(LidarSr, McDropoutSamplesOnlyWhenAsked) {
  torch::NoGradGuard ng;
  torch::manual_seed(1);
  LidarSrNet net(small_lidarsr());
  net->eval();
  auto x = torch::rand({1, 1, 4, 32});
  EXPECT_TRUE(torch::equal(net->forward(x), net->forward(x)));
  net->set_mc_dropout(true);
  EXPECT_TRUE(net->mc_dropout());
  EXPECT_FALSE(torch::equal(net->forward(x), net->forward(x)));
  net->set_mc_dropout(false);
  EXPECT_TRUE(torch::equal(net->forward(x), net->forward(x)));
}

TEST(Iln, ParameterCountIsThePapers) {
  // The paper's Table 9: 1.3 M (the authors' iln_2d: EDSR 16x64, depth 2, 8 heads).
  EXPECT_EQ(IlnNet(IlnConfig{})->parameter_count(), 1278017);
}

TEST(Iln, MeasuredRowsSitOnCellCentres) {
  // 4 -> 16 rows: output row 4k is low-res row k exactly; its neighbours are k and k+1.
  auto [rows, cols] = output_positions({4, 8}, {16, 8});
  EXPECT_FLOAT_EQ(rows[8 * 8].item<float>(), 2.f);   // output row 8 -> low row 2
  EXPECT_FLOAT_EQ(rows[9 * 8].item<float>(), 2.25f);
  EXPECT_FLOAT_EQ(cols[3].item<float>(), 3.f);        // same width: column c -> c
  auto q = query_neighbours(rows, cols, {4, 8});
  auto idx = q.index[8 * 8 + 3];  // output (8, 3)
  EXPECT_EQ(idx[0].item<int64_t>(), 2 * 8 + 3);
  EXPECT_EQ(idx[1].item<int64_t>(), 2 * 8 + 4);
  EXPECT_EQ(idx[2].item<int64_t>(), 3 * 8 + 3);
  EXPECT_EQ(idx[3].item<int64_t>(), 3 * 8 + 4);
  EXPECT_TRUE(torch::allclose(q.offset[8 * 8 + 3][0], torch::zeros({2})));
  // The last column's right neighbour wraps to column 0 (360 degrees); the last row clamps.
  auto last = q.index[15 * 8 + 7];
  EXPECT_EQ(last[1].item<int64_t>(), 3 * 8 + 0);
  EXPECT_EQ(last[3].item<int64_t>(), 3 * 8 + 0);
  EXPECT_EQ(last[2].item<int64_t>(), 3 * 8 + 7);
  EXPECT_FLOAT_EQ(q.offset[15 * 8 + 7][1][1].item<float>(), -2.f);
}

TEST(Iln, OutputIsAWeightedMeanOfTheNeighbours) {
  torch::NoGradGuard ng;
  torch::manual_seed(3);
  IlnNet net(small_iln());
  net->eval();
  auto x = torch::rand({2, 1, 4, 16});
  auto y = net->forward(x);
  ASSERT_EQ(y.sizes(), (std::vector<int64_t>{2, 1, 16, 16}));
  auto [rows, cols] = output_positions({4, 16}, {16, 16});
  auto q = query_neighbours(rows, cols, {4, 16});
  auto vals = x.flatten(1).index_select(1, q.index.reshape({-1})).reshape({2, -1, 4});
  auto flat = y.flatten(1);
  EXPECT_TRUE((flat >= std::get<0>(vals.min(2)) - 1e-6).all().item<bool>());
  EXPECT_TRUE((flat <= std::get<0>(vals.max(2)) + 1e-6).all().item<bool>());
}

TEST(Iln, OneModelAnswersAnyOutputSize) {
  torch::NoGradGuard ng;
  torch::manual_seed(4);
  IlnNet net(small_iln());
  net->eval();
  auto x = torch::rand({1, 1, 4, 16});
  auto y16 = net->forward(x);
  net->set_output_size({32, 16});
  auto y32 = net->forward(x);
  ASSERT_EQ(y32.sizes(), (std::vector<int64_t>{1, 1, 32, 16}));
  // Row 2i of the 32-row output is the query of row i of the 16-row one.
  EXPECT_TRUE(torch::allclose(y32.index({0, 0, torch::indexing::Slice(0, 32, 2)}), y16[0][0], 1e-5, 1e-6));
  EXPECT_THROW(net->set_output_size({0, 16}), UsageError);
}

TEST(Iln, WeightLayerAttentionIsTheFormula) {
  torch::NoGradGuard ng;
  torch::manual_seed(5);
  WeightLayer layer(16, 4, 0.0);
  layer->eval();
  auto x = torch::randn({5, 4, 16});
  // Pre-norm multi-head attention and MLP, written with matmuls.
  auto h = layer->norm1(x);
  auto qkv = layer->qkv(h).reshape({5, 4, 3, 4, 4}).permute({2, 0, 3, 1, 4});
  auto attn = torch::softmax(torch::matmul(qkv[0], qkv[1].transpose(-2, -1)) / 2.0, -1);
  auto o = torch::matmul(attn, qkv[2]).transpose(1, 2).reshape({5, 4, 16});
  auto ref = x + layer->proj(o);
  ref = ref + layer->fc2(torch::gelu(layer->fc1(layer->norm2(ref))));
  EXPECT_TRUE(torch::allclose(layer->forward(x), ref, 1e-5, 1e-6));
}

TEST(Iln, TrainingLossDrawsQueriesAndHasGradients) {
  torch::manual_seed(6);
  IlnConfig c = small_iln();
  c.train_queries = 40;
  IlnNet net(c);
  net->train();
  auto x = torch::rand({2, 1, 4, 16}), y = torch::rand({2, 1, 16, 16});
  auto loss = net->training_loss(x, y);
  loss.backward();
  EXPECT_GT(loss.item<float>(), 0.f);
  EXPECT_GT(net->weight_head->weight.grad().abs().sum().item<float>(), 0.f);
}

TEST(NetworkSpec, JsonRoundTripAndErrors) {
  for (const NetworkSpec& s : {NetworkSpec(small_lidarsr()), NetworkSpec(small_iln()),
                               NetworkSpec(preset("tulip_base", {16, 1024}, {64, 1024}))}) {
    const NetworkSpec back = spec_from_json(spec_to_json(s), "test");
    EXPECT_EQ(back.kind, s.kind);
    EXPECT_EQ(back.low(), s.low());
    EXPECT_EQ(back.high(), s.high());
    EXPECT_EQ(back.lidarsr == s.lidarsr && back.iln == s.iln && back.tulip == s.tulip, true) << s.name();
  }
  EXPECT_THROW(spec_from_json({{"kind", "unet"}, {"config", nlohmann::json::object()}}, "x"), DataError);
  EXPECT_THROW(spec_from_json({{"kind", "iln"}, {"config", {{"heds", 8}}}}, "x"), DataError);
  EXPECT_THROW(spec_from_json({{"kind", "lidarsr"}, {"config", {{"filters", "many"}}}}, "x"), DataError);
  // A config claiming an absurd network is refused before anything is allocated.
  EXPECT_THROW(spec_from_json({{"kind", "lidarsr"}, {"config", {{"filters", 1 << 20}}}}, "x"), DataError);
  EXPECT_THROW(spec_from_json({{"kind", "iln"}, {"config", {{"features", 1 << 20}, {"heads", 1}}}}, "x"), DataError);
  EXPECT_THROW(spec_from_json({{"kind", "iln"}, {"config", {{"resblocks", 1000000}}}}, "x"), DataError);
  EXPECT_THROW(parse_kind("srgan"), UsageError);
}

TEST(NetworkCheckpoint, EveryKindRoundTripsWithItsDescription) {
  torch::NoGradGuard ng;
  const fs::path dir = tulip::testing::fresh_path("test_baseline_ckpt");
  fs::remove_all(dir);
  fs::create_directories(dir);
  for (const NetworkSpec& s : {NetworkSpec(small_lidarsr()), NetworkSpec(small_iln())}) {
    Network net = make_network(s, 7);
    net->eval();
    const std::string path = (dir / (s.name() + ".pth")).string();
    save_checkpoint(path, *net);
    const Checkpoint ck = read_checkpoint(path);
    ASSERT_TRUE(ck.network.has_value());
    EXPECT_EQ(ck.network->kind, s.kind);
    EXPECT_FALSE(ck.config.has_value());  // not a TULIP architecture
    Network back = load_network(path, "", torch::kCPU);
    EXPECT_EQ(back->kind(), s.kind);
    auto x = torch::rand({1, 1, s.low()[0], s.low()[1]});
    EXPECT_TRUE(torch::equal(net->forward(x), back->forward(x))) << s.name();
    // TULIP-only paths say what the file holds.
    try {
      load_tulip(path, "", torch::kCPU);
      ADD_FAILURE() << "loaded a " << s.name() << " checkpoint as TULIP";
    } catch (const DataError& e) {
      EXPECT_NE(std::string(e.what()).find("holds a " + s.name() + " network"), std::string::npos) << e.what();
    }
  }
  // Weights of another kind: one error listing the mismatches.
  Network other = make_network(NetworkSpec(small_iln()), 1);
  EXPECT_THROW(load_state_dict(*other, read_checkpoint((dir / "lidarsr.pth").string()).model, "lidarsr.pth"),
               DataError);
  fs::remove_all(dir);
}

}  // namespace
