// The demo's network, shared by `tulip demo` and `tulip bench train`.
#pragma once
#include <cstdint>

#include "model/config.h"

namespace tulip::cli {

// TULIP's structure, narrower, at `width` columns; drop path off by default
// (a short run learns faster without it). Its weights do not depend on the width, so
// the demo trains on crops of the scans (many more steps in the time budget)
// and runs on whole 1024-column scans.
inline ModelConfig demo_model(int embed_dim, int64_t width, double drop_path = 0) {
  ModelConfig c = preset("tulip_base", {16, width}, {64, width});
  c.embed_dim = embed_dim;
  c.num_heads = {1, 2, 4, 8};
  c.drop_path_rate = drop_path;
  return c;
}

}  // namespace tulip::cli
