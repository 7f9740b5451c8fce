// When a run ends: the schedule (epochs, or a budget of training minutes), a
// wall-time or step limit, or a signal. Every rank must stop at the same
// step, or the next collective would hang, so the limits are agreed on.
#pragma once
#include <chrono>
#include <cstdint>

#include "train/distributed.h"
#include "train/state.h"
#include "train/trainer.h"

namespace tulip {

class StopPolicy {
 public:
  explicit StopPolicy(const TrainOptions& opt);

  // The wall-time limit counts from here (the loop's start, not the setup's).
  void start() { start_ = std::chrono::steady_clock::now(); }
  bool by_time() const { return budget_minutes_ > 0; }
  // Training seconds left of the budget (0 when training by epochs).
  double budget_left(const TrainState& st) const;
  // The time budget is used up (never when training by epochs).
  bool budget_spent(const TrainState& st) const;
  // The schedule has run to its end.
  bool finished(const TrainState& st) const { return st.epoch >= epochs_ || budget_spent(st); }
  // A collective, called by every rank after every micro-step: true on all
  // ranks when any of them saw a signal or a limit, at an optimizer-step
  // boundary (micro-steps between boundaries never end a run).
  bool agreed_stop(Distributed& dist, const TrainState& st, bool boundary) const;

 private:
  int epochs_;
  double budget_minutes_, max_minutes_;
  int64_t max_steps_;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace tulip
