// The compute device is a parameter everywhere: "cpu", "cuda", "cuda:N".
#pragma once
#include <torch/torch.h>

#include <string>

namespace tulip {

// Throws UsageError for an unknown name or a CUDA device this build or
// machine does not have.
torch::Device parse_device(const std::string& name);

}  // namespace tulip
