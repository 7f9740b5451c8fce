// What a run tells: log.jsonl records (rank 0; a step, epoch and resume
// record each), the progress line with the ETA or the budget left, the epoch
// summary, and the median step time.
#pragma once
#include <chrono>
#include <cstddef>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "train/state.h"
#include "train/stop_policy.h"
#include "train/trainer.h"
#include "train/validation.h"
#include "util/progress.h"

namespace tulip {

struct StepRecord {
  int epoch = 0;
  int64_t index = 0;             // micro-step in the epoch
  double loss = 0, lr = 0;
  double trained_before = 0;     // training seconds before this step
  size_t samples = 0;            // in this step, all ranks
};

class TrainReport {
 public:
  TrainReport(const TrainOptions& opt, const StopPolicy& stop, bool main, size_t steps_per_epoch);

  void resumed(const std::string& from, const TrainState& st);
  void start_epoch();
  // Seconds since the previous step (or the epoch's start): the step's time,
  // data included; kept for the median after this call's first 20 steps.
  double step_time();
  void step(const StepRecord& rec, const TrainState& st);
  // Ends the progress line; the epoch's seconds so far.
  double end_epoch();
  void validated(int epoch, double train_loss, const ValResult& v) const;
  void epoch(const nlohmann::json& record) { write(record); }
  void stopped(const TrainState& st, const std::string& checkpoint) const;
  // The median step time (0 when fewer than 21 steps ran): a few steps
  // stalled by another process do not move it.
  double median_step_seconds();

 private:
  void write(const nlohmann::json& record);
  std::string progress_line(const StepRecord& rec, const TrainState& st, double samples_per_s) const;

  const TrainOptions& opt_;
  const StopPolicy& stop_;
  bool main_;
  size_t steps_per_epoch_;
  std::ofstream log_;
  Progress progress_;
  using Clock = std::chrono::steady_clock;
  Clock::time_point epoch_start_, last_step_;
  int64_t steps_in_epoch_ = 0, steps_in_call_ = 0;
  size_t samples_in_epoch_ = 0;
  std::vector<double> step_times_;
};

}  // namespace tulip
