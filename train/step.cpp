#include "train/step.h"

#include <cmath>
#include <string>
#include <vector>

#include "train/autocast.h"
#include "util/error.h"

namespace tulip {

TrainStep::TrainStep(Network& net, FlatAdamW& optimizer, LossScaler& scaler, Distributed& dist, int accum_iter,
                     bool autocast)
    : net_(net), optimizer_(optimizer), scaler_(scaler), dist_(dist), accum_iter_(accum_iter), autocast_(autocast) {}

torch::Tensor TrainStep::loss_of(const torch::Tensor& input, const torch::Tensor& target) {
  AutocastScope scope(input.device(), autocast_);
  return net_->training_loss(input, target);
}

void TrainStep::optimizer_step() {
  std::vector<torch::Tensor> grads = optimizer_.gradients();
  dist_.average(grads);
  bool step_ok = true;
  if (scaler_.enabled) {
    bool inf = false;
    for (auto& g : grads) {
      g.div_(scaler_.scale);
      if (!torch::isfinite(g).all().item<bool>()) inf = true;
    }
    step_ok = scaler_.update(inf);  // an overflow skips the step and lowers the scale
  }
  if (step_ok) optimizer_.step();
  optimizer_.zero_grad();
}

StepOutcome TrainStep::run(const torch::Tensor& input, const torch::Tensor& target, int64_t index) {
  const torch::Tensor loss = loss_of(input, target);
  StepOutcome out;
  out.loss = loss.item<double>();
  if (!std::isfinite(out.loss)) throw DataError("training diverged: loss is " + std::to_string(out.loss));
  (loss * (scaler_.enabled ? scaler_.scale : 1.0) / accum_iter_).backward();
  out.boundary = (index + 1) % accum_iter_ == 0;
  if (out.boundary) optimizer_step();
  return out;
}

}  // namespace tulip
