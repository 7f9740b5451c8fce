// Range images in and out of the network's tensors: a batch of images as one
// (n, 1, rows, cols) float tensor on a device, and one image back from a
// (rows, cols) or (1, rows, cols) tensor on any device.
#pragma once
#include <torch/torch.h>

#include <cstddef>

#include "data/transforms.h"

namespace tulip {

// `n` images of one shape starting at `first`.
torch::Tensor images_to_tensor(const Image* first, size_t n, const torch::Device& device);

Image tensor_to_image(const torch::Tensor& t);

}  // namespace tulip
