#include "model/linear.h"

#include <cmath>

namespace tulip {

namespace {
thread_local bool skip_init = false;
}  // namespace

SkipWeightInit::SkipWeightInit() : before_(skip_init) { skip_init = true; }
SkipWeightInit::~SkipWeightInit() { skip_init = before_; }
bool weight_init_skipped() { return skip_init; }

LinearImpl::LinearImpl(const torch::nn::LinearOptions& options_) : options(options_) { reset(); }

// As torch::nn::Linear: weights kaiming-uniform (a = sqrt 5), bias uniform
// in +-1/sqrt(fan_in), in this order.
void LinearImpl::reset() {
  weight = register_parameter("weight", torch::empty({options.out_features(), options.in_features()}));
  bias = options.bias() ? register_parameter("bias", torch::empty(options.out_features()))
                        : register_parameter("bias", {}, /*requires_grad=*/false);
  if (skip_init) return;
  torch::nn::init::kaiming_uniform_(weight, std::sqrt(5.0));
  if (bias.defined()) {
    const double bound = 1.0 / std::sqrt(double(options.in_features()));
    torch::nn::init::uniform_(bias, -bound, bound);
  }
}

void LinearImpl::pretty_print(std::ostream& stream) const {
  stream << "tulip::Linear(in_features=" << options.in_features() << ", out_features=" << options.out_features()
         << ", bias=" << options.bias() << ")";
}

}  // namespace tulip
