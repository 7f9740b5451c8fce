#include "model/image_tensor.h"

#include <algorithm>

#include "util/error.h"

namespace tulip {

torch::Tensor images_to_tensor(const Image* first, size_t n, const torch::Device& device) {
  const int rows = n ? first[0].rows : 0, cols = n ? first[0].cols : 0;
  auto t = torch::empty({int64_t(n), 1, rows, cols});
  for (size_t i = 0; i < n; ++i) {
    if (first[i].rows != rows || first[i].cols != cols) throw UsageError("a batch holds images of different shapes");
    std::copy(first[i].data.begin(), first[i].data.end(), t[int64_t(i)].data_ptr<float>());
  }
  return t.to(device);
}

Image tensor_to_image(const torch::Tensor& t) {
  auto c = t.to(torch::kCPU, torch::kFloat32).contiguous();
  Image im(int(c.size(-2)), int(c.size(-1)));
  if (size_t(c.numel()) != im.size()) throw UsageError("a tensor of more than one image taken as one");
  std::copy(c.data_ptr<float>(), c.data_ptr<float>() + im.size(), im.data.begin());
  return im;
}

}  // namespace tulip
