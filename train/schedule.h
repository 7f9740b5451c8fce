// Learning-rate schedule of the reference (docs/reference.md, Training): per iteration, linear
// warmup then half-cycle cosine down to min_lr.
#pragma once

namespace tulip {

struct LrSchedule {
  double base_lr = 5e-4;
  double min_lr = 0.0;
  double warmup_epochs = 60;
  double epochs = 600;

  // `epoch` is fractional: epoch index + step / steps_per_epoch.
  double at(double epoch) const;
};

}  // namespace tulip
