#include "train/trainer.h"

#include <filesystem>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "data/dataset.h"
#include "data/loader.h"
#include "data/random.h"
#include "model/checkpoint.h"
#include "model/device.h"
#include "train/checkpoint_policy.h"
#include "train/flat_adamw.h"
#include "train/progress_report.h"
#include "train/schedule.h"
#include "train/state.h"
#include "train/step.h"
#include "train/stop_policy.h"
#include "train/validation.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/stop_signal.h"

namespace fs = std::filesystem;

namespace tulip {
namespace {

void check_options(const TrainOptions& opt) {
  if (opt.batch < 1 || opt.accum_iter < 1 || opt.epochs < 1)
    throw UsageError("batch, accum_iter and epochs must be at least 1, got " + std::to_string(opt.batch) + ", " +
                     std::to_string(opt.accum_iter) + " and " + std::to_string(opt.epochs));
  if (opt.budget_minutes < 0 || opt.warmup_minutes < 0 ||
      (opt.warmup_minutes > 0 && opt.warmup_minutes >= opt.budget_minutes))
    throw UsageError("the warmup (" + std::to_string(opt.warmup_minutes) + " min) needs a larger time budget (" +
                     std::to_string(opt.budget_minutes) + " min), and neither may be negative");
}

struct TrainData {
  std::unique_ptr<Dataset> train, val;  // val: null without a validation split
};

// The splits; the model's sizes must match what they yield.
TrainData open_data(const TrainOptions& opt, const Distributed& dist) {
  DataConfig dc = data_config(opt.data, opt.profile, opt.factor, opt.model.log_transform());
  dc.low_root = opt.low_data;
  dc.transform.roll = opt.roll;
  dc.transform.crop_width = opt.crop_width;
  TrainData d;
  d.train = std::make_unique<Dataset>(dc, Split::Train);
  try {
    d.val = std::make_unique<Dataset>(dc, Split::Val);
  } catch (const DataError& e) {
    if (dist.is_main() && opt.eval_every > 0) std::cerr << "note: no validation split (" << e.what() << ")\n";
  }
  const Dataset& t = *d.train;
  const Size2 low = opt.model.low(), high = opt.model.high(), data_low{t.input_rows(), t.cols()},
              data_high{t.target_rows(), t.cols()};
  if (low != data_low || high != data_high)
    throw UsageError("model sizes " + size_text(low) + " -> " + size_text(high) + " do not fit the data (" +
                     size_text(data_low) + " -> " + size_text(data_high) +
                     "); set the low / high image sizes or the crop width to match");
  if (t.size() < size_t(opt.batch) * dist.world_size())
    throw DataError(opt.data + ": " + std::to_string(t.size()) + " training files, fewer than one batch of " +
                    std::to_string(opt.batch * dist.world_size()));
  return d;
}

// AdamW groups of the reference: weight decay on tensors with >= 2 dims only.
std::vector<torch::optim::OptimizerParamGroup> param_groups(Network& net, double wd) {
  std::vector<torch::Tensor> decay, no_decay;
  for (auto& p : net->named_parameters()) {
    if (!p.value().requires_grad()) continue;
    (p.value().dim() >= 2 ? decay : no_decay).push_back(p.value());
  }
  std::vector<torch::optim::OptimizerParamGroup> g;
  auto with_decay = std::make_unique<torch::optim::AdamWOptions>();
  with_decay->weight_decay(wd);
  auto without = std::make_unique<torch::optim::AdamWOptions>();
  without->weight_decay(0.0);
  g.emplace_back(no_decay, std::move(without));
  g.emplace_back(decay, std::move(with_decay));
  return g;
}

double lr_of(torch::optim::AdamW& optim) {
  return static_cast<torch::optim::AdamWOptions&>(optim.param_groups()[0].options()).lr();
}

void set_lr(torch::optim::AdamW& optim, double lr) {
  for (auto& g : optim.param_groups()) static_cast<torch::optim::AdamWOptions&>(g.options()).lr(lr);
}

// Mixed precision: fp16 on CUDA unless turned off, bf16 on the CPU when asked.
bool autocast_on(const TrainOptions& opt, const torch::Device& device) {
  return device.is_cuda() ? opt.amp : opt.cpu_amp;
}

void write_run_json(const TrainOptions& opt, const Distributed& dist, bool amp) {
  fs::create_directories(opt.out);
  const nlohmann::json run = {{"data", opt.data},
                              {"low_data", opt.low_data},
                              {"profile", opt.profile.name},
                              {"model", opt.model.name()},
                              {"architecture", opt.model_name},
                              {"init", opt.init},
                              {"model_config", spec_to_json(opt.model)["config"]},
                              {"factor", opt.factor},
                              {"epochs", opt.epochs},
                              {"batch", opt.batch},
                              {"world_size", dist.world_size()},
                              {"accum_iter", opt.accum_iter},
                              {"lr", opt.lr},
                              {"min_lr", opt.min_lr},
                              {"warmup_epochs", opt.warmup_epochs},
                              {"budget_minutes", opt.budget_minutes},
                              {"warmup_minutes", opt.warmup_minutes},
                              {"weight_decay", opt.weight_decay},
                              {"crop_width", opt.crop_width},
                              {"roll", opt.roll},
                              {"seed", opt.seed},
                              {"device", opt.device},
                              {"amp", amp}};
  write_atomic((fs::path(opt.out) / "run.json").string(), run.dump(2) + "\n");
}

LoaderOptions loader_options(const TrainOptions& opt, const Distributed& dist) {
  LoaderOptions lo;
  lo.batch = size_t(opt.batch);
  lo.shuffle = true;
  lo.drop_last = true;
  lo.augment = true;
  lo.seed = opt.seed;
  lo.rank = dist.rank();
  lo.world = dist.world_size();
  lo.workers = opt.workers;
  return lo;
}

torch::Tensor to_tensor(std::vector<float>& v, size_t b, int rows, int cols, const torch::Device& d) {
  return torch::from_blob(v.data(), {int64_t(b), 1, rows, cols}, torch::kFloat32).to(d, /*non_blocking=*/false).clone();
}

// The default CPU generator draws the drop-path masks; a run stopped inside
// an epoch keeps its state, so the resumed run draws the same ones.
torch::Tensor cpu_rng_state() {
  auto g = at::detail::getDefaultCPUGenerator();
  std::lock_guard<std::mutex> lock(g.mutex());
  return g.get_state();
}
void set_cpu_rng_state(const torch::Tensor& state) {
  auto g = at::detail::getDefaultCPUGenerator();
  std::lock_guard<std::mutex> lock(g.mutex());
  g.set_state(state);
}

// The network in training mode on its device, before the optimizer sees its parameters.
Network network_on(const TrainOptions& opt, const torch::Device& device) {
  Network net = make_network(opt.model, opt.seed);
  net->to(device);
  net->train();
  return net;
}

// One run: the pieces a loop over epochs needs, and the loop.
class Trainer {
 public:
  Trainer(const TrainOptions& opt, Distributed& dist, const torch::Device& device, TrainData data);
  TrainResult run();

 private:
  enum class EpochEnd { complete, budget_spent, stopped };
  void restore();
  void begin_epoch();
  EpochEnd run_epoch();
  void end_epoch(bool last);
  void stop_inside_epoch();
  double schedule_position() const;
  void finish_result();

  const TrainOptions& opt_;
  Distributed& dist_;
  const torch::Device device_;
  const bool main_;
  TrainData data_;
  Network net_;
  torch::optim::AdamW optim_;
  TrainState st_;
  CheckpointPolicy checkpoints_;
  std::unique_ptr<FlatAdamW> flat_;
  std::unique_ptr<Loader> loader_;
  std::unique_ptr<TrainReport> report_;
  StopPolicy stop_;
  LrSchedule sched_;
  TrainResult res_;
};

Trainer::Trainer(const TrainOptions& opt, Distributed& dist, const torch::Device& device, TrainData data)
    : opt_(opt),
      dist_(dist),
      device_(device),
      main_(dist.is_main()),
      data_(std::move(data)),
      net_(network_on(opt, device)),
      optim_(param_groups(net_, opt.weight_decay), torch::optim::AdamWOptions(opt.lr).betas({0.9, 0.95}).eps(1e-8)),
      checkpoints_(opt, main_, net_, optim_, st_),
      stop_(opt),
      sched_(stop_.by_time() ? LrSchedule{opt.lr, opt.min_lr, opt.warmup_minutes, opt.budget_minutes}
                             : LrSchedule{opt.lr, opt.min_lr, opt.warmup_epochs, double(opt.epochs)}) {
  std::vector<torch::Tensor> params;
  for (auto& p : net_->parameters()) params.push_back(p);
  dist_.broadcast(params);
  restore();
  flat_ = std::make_unique<FlatAdamW>(optim_);  // after the restore: it moves the restored state into its buffers
  if (main_) {
    remove_abandoned_temporaries(opt_.out);  // checkpoints half-written by a killed run
    write_run_json(opt_, dist_, autocast_on(opt_, device_));
  }
  loader_ = std::make_unique<Loader>(*data_.train, loader_options(opt_, dist_));
  if (loader_->batches() == 0) throw DataError(opt_.data + ": no full batch per rank; lower the batch size");
  report_ = std::make_unique<TrainReport>(opt_, stop_, main_, loader_->batches());
  if (!opt_.resume.empty()) report_->resumed(resume_path(opt_.resume), st_);
}

// Weights to start from: a resumed run's (with its optimizer and state), or
// a fine-tuning run's --init weights.
void Trainer::restore() {
  if (!opt_.init.empty() && opt_.resume.empty()) {
    load_state_dict(*net_, read_checkpoint(opt_.init).model, opt_.init);
    if (main_) std::cerr << "weights from " << opt_.init << "\n";
  }
  if (!opt_.resume.empty()) load_train_checkpoint(resume_path(opt_.resume), net_, optim_, st_);
  st_.scaler.enabled = opt_.amp && device_.is_cuda();
}

void Trainer::begin_epoch() {
  if (st_.step_in_epoch == 0) {
    // Per-epoch seeding makes a resumed run draw the same drop-path masks.
    torch::manual_seed(hash_key(opt_.seed, uint64_t(st_.epoch), uint64_t(dist_.rank()), 7));
    st_.epoch_loss_sum = 0;
    st_.epoch_loss_count = 0;
  } else if (st_.rng_state.defined()) {
    set_cpu_rng_state(st_.rng_state);
  }
  loader_->start(uint64_t(st_.epoch), size_t(st_.step_in_epoch));
  report_->start_epoch();
}

// Epochs, or minutes of training when the run has a time budget.
double Trainer::schedule_position() const {
  if (stop_.by_time()) return st_.train_seconds / 60;
  return st_.epoch + double(st_.step_in_epoch) / double(loader_->batches());
}

Trainer::EpochEnd Trainer::run_epoch() {
  TrainStep step(net_, *flat_, st_.scaler, dist_, opt_.accum_iter, autocast_on(opt_, device_));
  Batch batch;
  while (loader_->next(batch)) {
    const int64_t it = st_.step_in_epoch;
    const double trained_before = st_.train_seconds;
    if (it % opt_.accum_iter == 0) set_lr(optim_, sched_.at(schedule_position()));
    const StepOutcome out = step.run(to_tensor(batch.input, batch.size, batch.input_rows, batch.cols, device_),
                                     to_tensor(batch.target, batch.size, batch.target_rows, batch.cols, device_), it);
    if (out.boundary) ++st_.global_step;
    st_.epoch_loss_sum += out.loss;
    ++st_.epoch_loss_count;
    ++st_.step_in_epoch;
    if (st_.first_loss < 0) st_.first_loss = out.loss;
    const double dt = report_->step_time();
    // The ranks' mean, so that every rank sees the same schedule.
    st_.train_seconds += stop_.by_time() && dist_.world_size() > 1 ? dist_.sum(dt) / dist_.world_size() : dt;
    report_->step({st_.epoch, it, out.loss, lr_of(optim_), trained_before, batch.size * size_t(dist_.world_size())},
                  st_);
    // The budget ends the run like a last epoch (validation, checkpoints).
    if (out.boundary && stop_.budget_spent(st_)) return EpochEnd::budget_spent;
    if (stop_.agreed_stop(dist_, st_, out.boundary)) return EpochEnd::stopped;
  }
  return EpochEnd::complete;
}

void Trainer::end_epoch(bool last) {
  const int epoch = st_.epoch;
  const double train_loss = st_.epoch_loss_count ? st_.epoch_loss_sum / double(st_.epoch_loss_count) : 0.0;
  res_.last_loss = train_loss;
  if (res_.epochs_done == 0 && epoch == 0) res_.first_loss = train_loss;
  nlohmann::json record = {{"type", "epoch"}, {"epoch", epoch}, {"train_loss", train_loss},
                           {"global_step", st_.global_step}, {"seconds", report_->end_epoch()}};
  bool improved = false;
  if (data_.val && opt_.eval_every > 0 && ((epoch + 1) % opt_.eval_every == 0 || last)) {
    const ValResult v = main_ ? validate(net_, *data_.val, opt_, device_) : ValResult{};
    record["val_loss"] = v.loss;
    record["val_mae_m"] = v.mae_m;
    if (v.full) {
      record["val_chamfer_m2"] = v.chamfer;
      record["val_iou"] = v.iou;
    }
    res_.last_val_mae_m = v.mae_m;
    if (main_) {
      improved = st_.best_val_mae_m < 0 || v.mae_m < st_.best_val_mae_m;
      if (improved) st_.best_val_mae_m = v.mae_m;
    }
    report_->validated(epoch, train_loss, v);
  }
  report_->epoch(record);
  // The state now describes the start of the next epoch.
  ++st_.epoch;
  st_.step_in_epoch = 0;
  st_.rng_state = torch::Tensor();
  st_.finished = last;
  checkpoints_.end_of_epoch(epoch, last, improved, res_);
  res_.epochs_done++;
}

void Trainer::stop_inside_epoch() {
  report_->end_epoch();
  st_.rng_state = cpu_rng_state();
  // The mean of the steps this partial epoch ran, not 0.
  if (st_.epoch_loss_count > 0) res_.last_loss = st_.epoch_loss_sum / double(st_.epoch_loss_count);
  checkpoints_.stopped(res_);
  report_->stopped(st_, res_.last_checkpoint);
  res_.interrupted = stop_requested();
}

TrainResult Trainer::run() {
  st_.finished = stop_.finished(st_);
  stop_.start();
  while (!st_.finished) {
    begin_epoch();
    const EpochEnd end = run_epoch();
    if (end == EpochEnd::stopped) {
      stop_inside_epoch();
      break;
    }
    end_epoch(st_.epoch + 1 == opt_.epochs || end == EpochEnd::budget_spent);
  }
  dist_.barrier();
  finish_result();
  return res_;
}

void Trainer::finish_result() {
  res_.steps = st_.global_step;
  res_.finished = st_.finished;
  res_.train_seconds = st_.train_seconds;
  res_.step_seconds = report_->median_step_seconds();
  res_.best_val_mae_m = st_.best_val_mae_m;
  if (res_.first_loss == 0) res_.first_loss = st_.first_loss;
  const fs::path best = fs::path(opt_.out) / "best.pth";
  if (main_ && res_.best_checkpoint.empty() && fs::exists(best)) res_.best_checkpoint = best.string();
}

}  // namespace

TrainResult train(const TrainOptions& opt, Distributed& dist) {
  const torch::Device device = parse_device(opt.device);
  const ScopedThreads threads(opt.threads, dist.world_size());  // the caller's count back on return
  check_options(opt);
  return Trainer(opt, dist, device, open_data(opt, dist)).run();
}

}  // namespace tulip
