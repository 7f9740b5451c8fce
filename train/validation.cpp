#include "train/validation.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "eval/metrics.h"
#include "lidar/prediction.h"
#include "model/image_tensor.h"

namespace tulip {
namespace {

// Mean |out - target| in the network's space.
double loss_of(const float* out, const Image& high, bool log) {
  double l = 0;
  for (size_t k = 0; k < high.size(); ++k) l += std::abs(out[k] - (log ? std::log1p(high.data[k]) : high.data[k]));
  return l / double(high.size());
}

// MAE in metres of a prediction of a crop: clipped as the protocol does, no
// measured rows put back (the crop has no point geometry to score).
double crop_mae_m(const float* pred, const Image& high, const SensorProfile& profile) {
  SensorProfile cropped = profile;
  cropped.cols = high.cols;
  const std::vector<float> clipped = clip_prediction(pred, cropped, false);
  double s = 0;
  for (size_t k = 0; k < clipped.size(); ++k) s += std::abs(clipped[k] - high.data[k]);
  return s / double(clipped.size()) * profile.max_range;
}

void add_frame(ValResult& r, const Frame& f, const float* out, const float* pred, const TrainOptions& opt) {
  r.loss += loss_of(out, f.high, opt.model.log_transform());
  if (!r.full) {
    r.mae_m += crop_mae_m(pred, f.high, opt.profile);
    return;
  }
  const FrameMetrics m = evaluate_frame(f.high.data.data(), pred, opt.profile, opt.factor, Protocol::Official);
  r.mae_m += m.all.mae_m;
  r.chamfer += m.all.chamfer_sq_m2;
  r.iou += m.all.iou;
}

}  // namespace

ValResult validate(Network& net, const Dataset& val, const TrainOptions& opt, const torch::Device& device) {
  torch::NoGradGuard no_grad;
  net->eval();
  ValResult r;
  r.full = opt.crop_width == 0;
  const size_t n = opt.val_frames > 0 ? std::min<size_t>(val.size(), opt.val_frames) : val.size();
  for (size_t start = 0; start < n; start += size_t(opt.batch)) {
    std::vector<Frame> frames;
    std::vector<Image> inputs;
    for (size_t i = start; i < std::min(n, start + size_t(opt.batch)); ++i) {
      frames.push_back(val.frame(i));
      inputs.push_back(frames.back().input);
    }
    const torch::Tensor x = images_to_tensor(inputs.data(), inputs.size(), device);
    const torch::Tensor out = net->forward(x).to(torch::kCPU).contiguous();
    const torch::Tensor pred = opt.model.log_transform() ? torch::expm1(out) : out;
    for (size_t i = 0; i < frames.size(); ++i)
      add_frame(r, frames[i], out[int64_t(i)].data_ptr<float>(), pred[int64_t(i)].data_ptr<float>(), opt);
    r.frames += frames.size();
  }
  if (r.frames) {
    r.loss /= double(r.frames);
    r.mae_m /= double(r.frames);
    r.chamfer /= double(r.frames);
    r.iou /= double(r.frames);
  }
  net->train();
  return r;
}

}  // namespace tulip
