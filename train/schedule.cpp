#include "train/schedule.h"

#include <algorithm>
#include <cmath>

namespace tulip {

double LrSchedule::at(double epoch) const {
  if (epoch < warmup_epochs) return base_lr * epoch / warmup_epochs;
  const double span = std::max(epochs - warmup_epochs, 1e-12);
  const double t = std::min((epoch - warmup_epochs) / span, 1.0);
  return min_lr + (base_lr - min_lr) * 0.5 * (1.0 + std::cos(M_PI * t));
}

}  // namespace tulip
