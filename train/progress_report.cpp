#include "train/progress_report.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>

namespace tulip {
namespace {

double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

std::string fmt_duration(double s) {
  if (s >= 3600) return strprintf("%dh%02dm", int(s / 3600), int(s / 60) % 60);
  if (s >= 60) return strprintf("%dm%02ds", int(s / 60), int(s) % 60);
  return strprintf("%ds", int(s));
}

}  // namespace

TrainReport::TrainReport(const TrainOptions& opt, const StopPolicy& stop, bool main, size_t steps_per_epoch)
    : opt_(opt), stop_(stop), main_(main), steps_per_epoch_(steps_per_epoch) {
  if (main_) log_.open((std::filesystem::path(opt.out) / "log.jsonl").string(), std::ios::app);
}

void TrainReport::write(const nlohmann::json& record) {
  if (!log_) return;
  log_ << record.dump() << "\n";
  log_.flush();
}

// Step records after the checkpoint of a killed run were lost with it: this
// record says where the resumed run starts again.
void TrainReport::resumed(const std::string& from, const TrainState& st) {
  write({{"type", "resume"}, {"from", from}, {"epoch", st.epoch}, {"step", st.step_in_epoch},
         {"global_step", st.global_step}});
  if (main_)
    std::fprintf(stderr, "resumed from %s at epoch %d step %lld\n", from.c_str(), st.epoch + 1,
                 (long long)st.step_in_epoch);
}

void TrainReport::start_epoch() {
  epoch_start_ = last_step_ = Clock::now();
  steps_in_epoch_ = 0;
  samples_in_epoch_ = 0;
}

double TrainReport::step_time() {
  const double dt = seconds_since(last_step_);
  if (++steps_in_call_ > 20) step_times_.push_back(dt);  // the first steps allocate
  last_step_ = Clock::now();
  return dt;
}

std::string TrainReport::progress_line(const StepRecord& rec, const TrainState& st, double samples_per_s) const {
  // By time: the budget left; by epochs: the steps left at this epoch's pace.
  const bool by_time = stop_.by_time();
  const double left_steps = double(steps_per_epoch_ - size_t(st.step_in_epoch)) +
                            double(opt_.epochs - rec.epoch - 1) * double(steps_per_epoch_);
  const double eta = by_time ? stop_.budget_left(st) : seconds_since(epoch_start_) / double(steps_in_epoch_) * left_steps;
  const std::string of_epochs = by_time ? "" : "/" + std::to_string(opt_.epochs);
  return strprintf("epoch %d%s  step %lld/%zu  loss %.4f  lr %.2e  %.1f samples/s  %s %s", rec.epoch + 1,
                   of_epochs.c_str(), (long long)st.step_in_epoch, steps_per_epoch_, rec.loss, rec.lr, samples_per_s,
                   by_time ? "left" : "ETA", fmt_duration(eta).c_str());
}

void TrainReport::step(const StepRecord& rec, const TrainState& st) {
  ++steps_in_epoch_;
  samples_in_epoch_ += rec.samples;
  const double sps = double(samples_in_epoch_) / std::max(seconds_since(epoch_start_), 1e-9);
  write({{"type", "step"}, {"epoch", rec.epoch}, {"step", rec.index}, {"global_step", st.global_step},
         {"loss", rec.loss}, {"lr", rec.lr}, {"samples_per_s", sps}, {"train_seconds", rec.trained_before}});
  if (main_ && !opt_.quiet) progress_.update(progress_line(rec, st, sps));
}

double TrainReport::end_epoch() {
  progress_.finish();
  return seconds_since(epoch_start_);
}

void TrainReport::validated(int epoch, double train_loss, const ValResult& v) const {
  if (!main_) return;
  const std::string geometry =
      v.full ? strprintf(", CD %f m2, IoU %f", v.chamfer, v.iou) : std::string();
  std::fprintf(stderr, "epoch %d: train loss %.4f  val loss %.4f  val MAE %.3f m%s\n", epoch + 1, train_loss, v.loss,
               v.mae_m, geometry.c_str());
}

void TrainReport::stopped(const TrainState& st, const std::string& checkpoint) const {
  if (main_)
    std::fprintf(stderr, "stopped at epoch %d step %lld; saved %s\n", st.epoch + 1, (long long)st.step_in_epoch,
                 checkpoint.c_str());
}

double TrainReport::median_step_seconds() {
  if (step_times_.empty()) return 0;
  std::nth_element(step_times_.begin(), step_times_.begin() + step_times_.size() / 2, step_times_.end());
  return step_times_[step_times_.size() / 2];
}

}  // namespace tulip
