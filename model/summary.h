// Shapes and multiply-add count of one forward pass, derived analytically
// from a configuration (for `tulip info`).
#pragma once
#include <string>
#include <vector>

#include "model/config.h"

namespace tulip {

struct StageSummary {
  std::string name;  // "encoder 0", "decoder 1", ...
  Size2 grid;        // token grid
  int64_t dim, heads, depth;
  Size2 window, shift;  // window used and shift of the odd (shifted) blocks
  int64_t macs;         // blocks + this stage's resampling/skip projection
};

struct ArchSummary {
  std::vector<StageSummary> stages;
  int64_t embed_macs, head_macs, macs;  // macs = total for batch 1
};

// Counts multiply-adds of linear layers, convolutions and the two attention
// matmuls (QK^T and AV); norms, softmax and activations are not counted.
ArchSummary summarize(const ModelConfig& cfg);

}  // namespace tulip
