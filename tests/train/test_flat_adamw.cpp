#include <gtest/gtest.h>

#include <algorithm>

#include "model/config.h"
#include "model/tulip.h"
#include "tests/train/train_fixture.h"
#include "train/flat_adamw.h"

using namespace tulip;
using namespace tulip::testing;

namespace {

// The trainer's two groups: weight decay on tensors of >= 2 dims only.
std::unique_ptr<torch::optim::AdamW> make_optimizer(TulipNet& net) {
  std::vector<torch::Tensor> decay, no_decay;
  for (auto& p : net->parameters()) (p.dim() >= 2 ? decay : no_decay).push_back(p);
  std::vector<torch::optim::OptimizerParamGroup> g;
  auto o1 = std::make_unique<torch::optim::AdamWOptions>(2e-3);
  o1->weight_decay(0.05).betas({0.9, 0.95});
  auto o2 = std::make_unique<torch::optim::AdamWOptions>(2e-3);
  o2->weight_decay(0.0).betas({0.9, 0.95});
  g.emplace_back(no_decay, std::move(o2));
  g.emplace_back(decay, std::move(o1));
  return std::make_unique<torch::optim::AdamW>(g, torch::optim::AdamWOptions(2e-3));
}

struct TrainRun {
  TulipNet net;
  std::unique_ptr<torch::optim::AdamW> optim;
  std::unique_ptr<FlatAdamW> flat;
};

TrainRun make_run(const ModelConfig& cfg) {
  TrainRun r{make_tulip(cfg, 5), nullptr, nullptr};
  r.net->train();
  r.optim = make_optimizer(r.net);
  return r;
}

void train_steps(TrainRun& r, int steps, const ModelConfig& cfg, int first) {
  for (int i = first; i < first + steps; ++i) {
    torch::manual_seed(100 + i);
    auto x = torch::rand({2, 1, cfg.img_size[0], cfg.img_size[1]});
    auto y = torch::rand({2, 1, cfg.target_img_size[0], cfg.target_img_size[1]});
    auto loss = (r.net->forward(x) - y).abs().mean();
    loss.backward();
    if (r.flat) {
      r.flat->step();
      r.flat->zero_grad();
    } else {
      r.optim->step();
      r.optim->zero_grad();
    }
  }
}

double max_param_diff(TrainRun& a, TrainRun& b) {
  auto pa = a.net->parameters(), pb = b.net->parameters();
  double m = 0;
  for (size_t i = 0; i < pa.size(); ++i) m = std::max(m, (pa[i] - pb[i]).abs().max().item<double>());
  return m;
}

double max_state_diff(TrainRun& a, TrainRun& b) {
  auto pa = a.net->parameters(), pb = b.net->parameters();
  double m = 0;
  for (size_t i = 0; i < pa.size(); ++i) {
    auto& sa = static_cast<torch::optim::AdamWParamState&>(
        *a.optim->state().at(c10::guts::to_string(pa[i].unsafeGetTensorImpl())));
    auto& sb = static_cast<torch::optim::AdamWParamState&>(
        *b.optim->state().at(c10::guts::to_string(pb[i].unsafeGetTensorImpl())));
    EXPECT_EQ(sa.step(), sb.step());
    m = std::max(m, (sa.exp_avg() - sb.exp_avg()).abs().max().item<double>());
    m = std::max(m, (sa.exp_avg_sq() - sb.exp_avg_sq()).abs().max().item<double>());
  }
  return m;
}

}  // namespace

TEST(FlatAdamW, StepsExactlyAsAdamW) {
  auto dir = scratch("flat_adamw");
  const ModelConfig cfg = load_config(tiny_config(dir));
  TrainRun plain = make_run(cfg), flat = make_run(cfg);
  flat.flat = std::make_unique<FlatAdamW>(*flat.optim);
  ASSERT_TRUE(flat.flat->flat());
  EXPECT_EQ(flat.flat->gradients().size(), 2u) << "one gradient buffer per group";
  train_steps(plain, 4, cfg, 0);
  train_steps(flat, 4, cfg, 0);
  EXPECT_EQ(max_param_diff(plain, flat), 0.0);
  EXPECT_EQ(max_state_diff(plain, flat), 0.0);
  EXPECT_GT((plain.net->parameters()[0] - make_tulip(cfg, 5)->parameters()[0]).abs().max().item<double>(), 0.0)
      << "the steps moved the weights";
}

TEST(FlatAdamW, StepsExactlyAsAdamWOverManyChunksOnEveryThread) {
  // A group of several 64k-float chunks, split among the threads.
  auto dir = scratch("flat_adamw_chunks");
  ModelConfig cfg = load_config(tiny_config(dir));
  cfg.embed_dim = 48;
  cfg.img_size = {16, 256};
  cfg.target_img_size = {64, 256};
  at::set_num_threads(2);
  TrainRun plain = make_run(cfg), flat = make_run(cfg);
  flat.flat = std::make_unique<FlatAdamW>(*flat.optim);
  ASSERT_TRUE(flat.flat->flat());
  int64_t largest = 0;
  for (const auto& g : flat.flat->gradients()) largest = std::max(largest, g.numel());
  ASSERT_GT(largest, 4 * 65536) << "too small to take several chunks";
  train_steps(plain, 3, cfg, 0);
  train_steps(flat, 3, cfg, 0);
  EXPECT_EQ(max_param_diff(plain, flat), 0.0);
  EXPECT_EQ(max_state_diff(plain, flat), 0.0);
}

TEST(FlatAdamW, TakesOverARestoredStateAndContinuesIt) {
  auto dir = scratch("flat_adamw_resume");
  const ModelConfig cfg = load_config(tiny_config(dir));
  TrainRun plain = make_run(cfg), resumed = make_run(cfg);
  train_steps(plain, 5, cfg, 0);
  train_steps(resumed, 2, cfg, 0);  // plain AdamW so far: its state holds step 2
  resumed.flat = std::make_unique<FlatAdamW>(*resumed.optim);
  ASSERT_TRUE(resumed.flat->flat());
  train_steps(resumed, 3, cfg, 2);
  EXPECT_EQ(max_param_diff(plain, resumed), 0.0);
  EXPECT_EQ(max_state_diff(plain, resumed), 0.0);
}
