#include "train/stop_policy.h"

#include <algorithm>

#include "util/stop_signal.h"

namespace tulip {

StopPolicy::StopPolicy(const TrainOptions& opt)
    : epochs_(opt.epochs),
      budget_minutes_(opt.budget_minutes),
      max_minutes_(opt.max_minutes),
      max_steps_(opt.max_steps),
      start_(std::chrono::steady_clock::now()) {}

bool StopPolicy::budget_spent(const TrainState& st) const {
  return by_time() && st.train_seconds >= budget_minutes_ * 60;
}

double StopPolicy::budget_left(const TrainState& st) const {
  return by_time() ? std::max(0.0, budget_minutes_ * 60 - st.train_seconds) : 0.0;
}

bool StopPolicy::agreed_stop(Distributed& dist, const TrainState& st, bool boundary) const {
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const bool out_of_time = max_minutes_ > 0 && wall > max_minutes_ * 60;
  const bool out_of_steps = max_steps_ > 0 && st.global_step >= max_steps_;
  const double want = dist.sum((stop_requested() || out_of_time || out_of_steps) ? 1.0 : 0.0);
  return want > 0 && boundary;
}

}  // namespace tulip
