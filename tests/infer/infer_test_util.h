// Shared pieces of the infer tests: tiny networks (scratch folders: tests/support).
#pragma once
#include <gtest/gtest.h>

#include <string>

#include "model/config.h"
#include "model/tulip.h"
#include "tests/support/scratch.h"

namespace tulip::testing {

// A two-stage TULIP small enough for CPU tests; the reference's structure
// (window 2x8, patch 1x4, circular padding, unmerging, pixel shuffle, log).
inline tulip::ModelConfig tiny_config(tulip::Size2 low = {16, 1024}, tulip::Size2 high = {64, 1024},
                                      double drop_path = 0.1, double drop = 0.0) {
  tulip::ModelConfig c = tulip::preset("tulip_base", low, high);
  c.embed_dim = 8;
  c.depths = {2, 2};
  c.num_heads = {1, 2};
  c.drop_path_rate = drop_path;
  c.drop_rate = drop;
  c.attn_drop_rate = drop;
  return c;
}

// The largest element-wise difference of two tensors of one shape.
inline double max_diff(const torch::Tensor& a, const torch::Tensor& b) {
  EXPECT_EQ(a.sizes().vec(), b.sizes().vec());
  return (a.to(torch::kDouble) - b.to(torch::kDouble)).abs().max().item<double>();
}

}  // namespace tulip::testing
