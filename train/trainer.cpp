#include "train/trainer.h"

#include <ATen/autocast_mode.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "data/dataset.h"
#include "data/loader.h"
#include "data/random.h"
#include "eval/metrics.h"
#include "model/checkpoint.h"
#include "model/device.h"
#include "model/tulip.h"
#include "train/flat_adamw.h"
#include "train/schedule.h"
#include "train/state.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/progress.h"

namespace fs = std::filesystem;

namespace tulip {

namespace {
std::atomic<bool> g_stop{false};
void on_signal(int) { g_stop = true; }

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

std::string fmt_duration(double s) {
  char b[32];
  if (s >= 3600) std::snprintf(b, sizeof b, "%dh%02dm", int(s / 3600), int(s / 60) % 60);
  else if (s >= 60) std::snprintf(b, sizeof b, "%dm%02ds", int(s / 60), int(s) % 60);
  else std::snprintf(b, sizeof b, "%ds", int(s));
  return b;
}

torch::Tensor to_tensor(std::vector<float>& v, size_t b, int rows, int cols, const torch::Device& d) {
  return torch::from_blob(v.data(), {int64_t(b), 1, rows, cols}, torch::kFloat32).to(d, /*non_blocking=*/false).clone();
}

// AdamW groups of the reference: weight decay on tensors with >= 2 dims only.
std::vector<torch::optim::OptimizerParamGroup> param_groups(Network& net, double wd) {
  std::vector<torch::Tensor> decay, no_decay;
  for (auto& p : net->named_parameters()) {
    if (!p.value().requires_grad()) continue;
    (p.value().dim() >= 2 ? decay : no_decay).push_back(p.value());
  }
  std::vector<torch::optim::OptimizerParamGroup> g;
  auto o1 = std::make_unique<torch::optim::AdamWOptions>();
  o1->weight_decay(wd);
  auto o2 = std::make_unique<torch::optim::AdamWOptions>();
  o2->weight_decay(0.0);
  g.emplace_back(no_decay, std::move(o2));
  g.emplace_back(decay, std::move(o1));
  return g;
}

void set_lr(torch::optim::AdamW& optim, double lr) {
  for (auto& g : optim.param_groups()) static_cast<torch::optim::AdamWOptions&>(g.options()).lr(lr);
}

struct ValResult {
  double loss = 0, mae_m = 0, chamfer = 0, iou = 0;
  bool full = false;
  size_t frames = 0;
};

// Official-protocol metrics of the network on the validation frames.
ValResult validate(Network& net, const Dataset& val, const TrainOptions& opt, const torch::Device& device) {
  torch::NoGradGuard ng;
  net->eval();
  ValResult r;
  const size_t n = opt.val_frames > 0 ? std::min<size_t>(val.size(), opt.val_frames) : val.size();
  const bool full = opt.crop_width == 0;  // a crop breaks the azimuth geometry, so MAE only
  r.full = full;
  const bool log = opt.model.log_transform();
  for (size_t start = 0; start < n; start += size_t(opt.batch)) {
    const size_t b = std::min<size_t>(opt.batch, n - start);
    std::vector<Frame> frames;
    std::vector<float> in;
    for (size_t i = 0; i < b; ++i) {
      frames.push_back(val.frame(start + i));
      in.insert(in.end(), frames.back().input.data.begin(), frames.back().input.data.end());
    }
    const int h = frames[0].input.rows, W = frames[0].high.cols;
    auto out = net->forward(to_tensor(in, b, h, W, device)).to(torch::kCPU).contiguous();
    auto pred = log ? torch::expm1(out) : out;
    for (size_t i = 0; i < b; ++i) {
      const float* p = pred[int64_t(i)].data_ptr<float>();
      const Frame& f = frames[i];
      double l = 0;
      auto pn = out[int64_t(i)].data_ptr<float>();
      for (size_t k = 0; k < f.high.size(); ++k) {
        const float t = log ? std::log1p(f.high.data[k]) : f.high.data[k];
        l += std::abs(pn[k] - t);
      }
      r.loss += l / double(f.high.size());
      if (full) {
        FrameMetrics m = evaluate_frame(f.high.data.data(), p, opt.profile, opt.factor, Protocol::Official);
        r.mae_m += m.all.mae_m;
        r.chamfer += m.all.chamfer_sq_m2;
        r.iou += m.all.iou;
      } else {
        SensorProfile cropped = opt.profile;
        cropped.cols = W;
        auto clipped = clip_prediction(p, cropped, false);
        double s = 0;
        for (size_t k = 0; k < clipped.size(); ++k) s += std::abs(clipped[k] - f.high.data[k]);
        r.mae_m += s / double(clipped.size()) * opt.profile.max_range;
      }
    }
    r.frames += b;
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

class JsonlLog {
 public:
  JsonlLog(const std::string& path, bool enabled) {
    if (enabled) out_.open(path, std::ios::app);
  }
  void write(const nlohmann::json& j) {
    if (out_) {
      out_ << j.dump() << "\n";
      out_.flush();
    }
  }

 private:
  std::ofstream out_;
};

}  // namespace

void install_stop_handlers() {
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
}
bool stop_requested() { return g_stop; }
void request_stop() { g_stop = true; }

TrainResult train(const TrainOptions& opt, Distributed& dist) {
  const torch::Device device = parse_device(opt.device);
  const ScopedThreads threads(opt.threads, dist.world_size());  // the caller's count back on return
  if (opt.batch < 1 || opt.accum_iter < 1 || opt.epochs < 1)
    throw UsageError("batch, accum_iter and epochs must be at least 1, got " + std::to_string(opt.batch) + ", " +
                     std::to_string(opt.accum_iter) + " and " + std::to_string(opt.epochs));
  if (opt.budget_minutes < 0 || opt.warmup_minutes < 0 ||
      (opt.warmup_minutes > 0 && opt.warmup_minutes >= opt.budget_minutes))
    throw UsageError("the warmup (" + std::to_string(opt.warmup_minutes) + " min) needs a larger time budget (" +
                     std::to_string(opt.budget_minutes) + " min), and neither may be negative");
  const bool main = dist.is_main();

  // Data: the model's sizes must match what the dataset yields.
  DataConfig dc = data_config(opt.data, opt.profile, opt.factor, opt.model.log_transform());
  dc.low_root = opt.low_data;
  dc.transform.roll = opt.roll;
  dc.transform.crop_width = opt.crop_width;
  Dataset train_set(dc, Split::Train);
  std::unique_ptr<Dataset> val_set;
  try {
    val_set = std::make_unique<Dataset>(dc, Split::Val);
  } catch (const DataError& e) {
    if (main && opt.eval_every > 0) std::cerr << "note: no validation split (" << e.what() << ")\n";
  }
  const int64_t in_h = train_set.input_rows(), out_h = train_set.target_rows(), w = train_set.cols();
  const Size2 low = opt.model.low(), high = opt.model.high();
  if (low[0] != in_h || low[1] != w || high[0] != out_h || high[1] != w)
    throw UsageError("model sizes " + size_text(low) + " -> " + size_text(high) + " do not fit the data (" +
                     std::to_string(in_h) + "x" + std::to_string(w) + " -> " + std::to_string(out_h) + "x" +
                     std::to_string(w) + "); set the low / high image sizes or the crop width to match");
  if (train_set.size() < size_t(opt.batch) * dist.world_size())
    throw DataError(opt.data + ": " + std::to_string(train_set.size()) + " training files, fewer than one batch of " +
                    std::to_string(opt.batch * dist.world_size()));

  Network net = make_network(opt.model, opt.seed);
  net->to(device);
  net->train();
  {
    std::vector<torch::Tensor> ps;
    for (auto& p : net->parameters()) ps.push_back(p);
    dist.broadcast(ps);
  }
  torch::optim::AdamW optim(param_groups(net, opt.weight_decay),
                            torch::optim::AdamWOptions(opt.lr).betas({0.9, 0.95}).eps(1e-8));

  if (!opt.init.empty() && opt.resume.empty()) {
    load_state_dict(*net, read_checkpoint(opt.init).model, opt.init);
    if (main) std::cerr << "weights from " << opt.init << "\n";
  }
  TrainState st;
  st.scaler.enabled = opt.amp && device.is_cuda();
  if (!opt.resume.empty()) {
    load_train_checkpoint(resume_path(opt.resume), net, optim, st);
    st.scaler.enabled = opt.amp && device.is_cuda();
    if (main)
      std::cerr << "resumed from " << resume_path(opt.resume) << " at epoch " << st.epoch << " step "
                << st.step_in_epoch << "\n";
  }

  FlatAdamW flat(optim);  // after the restore: it moves the restored state into its buffers

  if (main) {
    fs::create_directories(opt.out);
    nlohmann::json run = {{"data", opt.data},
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
                          {"amp", st.scaler.enabled}};
    write_atomic((fs::path(opt.out) / "run.json").string(), run.dump(2) + "\n");
  }
  JsonlLog log((fs::path(opt.out) / "log.jsonl").string(), main);
  // Step records after the checkpoint of a killed run were lost with it: this
  // record says where the resumed run starts again.
  if (!opt.resume.empty())
    log.write({{"type", "resume"}, {"from", resume_path(opt.resume)}, {"epoch", st.epoch},
               {"step", st.step_in_epoch}, {"global_step", st.global_step}});

  LoaderOptions lo;
  lo.batch = size_t(opt.batch);
  lo.shuffle = true;
  lo.drop_last = true;
  lo.augment = true;
  lo.seed = opt.seed;
  lo.rank = dist.rank();
  lo.world = dist.world_size();
  lo.workers = opt.workers;
  Loader loader(train_set, lo);
  const size_t steps_per_epoch = loader.batches();
  if (steps_per_epoch == 0) throw DataError(opt.data + ": no full batch per rank; lower the batch size");

  // By time, the schedule's axis is minutes of training instead of epochs.
  const bool by_time = opt.budget_minutes > 0;
  const LrSchedule sched = by_time ? LrSchedule{opt.lr, opt.min_lr, opt.warmup_minutes, opt.budget_minutes}
                                   : LrSchedule{opt.lr, opt.min_lr, opt.warmup_epochs, double(opt.epochs)};
  const auto budget_spent = [&] { return by_time && st.train_seconds >= opt.budget_minutes * 60; };
  TrainResult res;
  const auto t_start = Clock::now();
  auto save = [&](const std::string& name) {
    if (!main) return std::string();
    const std::string p = (fs::path(opt.out) / name).string();
    save_train_checkpoint(p, net, optim, st, opt);
    return p;
  };
  bool stop = false;
  int64_t steps_here = 0;
  std::vector<double> step_times;  // after this call's first 20 steps
  Progress progress;

  st.finished = st.epoch >= opt.epochs || budget_spent();
  while (!st.finished && !stop) {
    const int epoch = st.epoch;
    if (st.step_in_epoch == 0) {
      // Per-epoch seeding makes a resumed run draw the same drop-path masks.
      torch::manual_seed(hash_key(opt.seed, uint64_t(epoch), uint64_t(dist.rank()), 7));
      st.epoch_loss_sum = 0;
      st.epoch_loss_count = 0;
    } else if (st.rng_state.defined()) {
      auto g = at::detail::getDefaultCPUGenerator();
      std::lock_guard<std::mutex> lock(g.mutex());
      g.set_state(st.rng_state);
    }
    loader.start(uint64_t(epoch), size_t(st.step_in_epoch));
    Batch batch;
    const auto t_epoch = Clock::now();
    auto t_step = t_epoch;
    int64_t done_here = 0;
    bool spent = false;  // the time budget ran out in this epoch
    while (loader.next(batch)) {
      const int64_t it = st.step_in_epoch;
      const double trained_before = st.train_seconds;
      if (it % opt.accum_iter == 0)
        set_lr(optim, sched.at(by_time ? st.train_seconds / 60 : epoch + double(it) / double(steps_per_epoch)));
      auto x = to_tensor(batch.input, batch.size, batch.input_rows, batch.cols, device);
      auto y = to_tensor(batch.target, batch.size, batch.target_rows, batch.cols, device);
      torch::Tensor loss;
      {
        if (st.scaler.enabled) at::autocast::set_enabled(true);
        loss = net->training_loss(x, y);
        if (st.scaler.enabled) {
          at::autocast::clear_cache();
          at::autocast::set_enabled(false);
        }
      }
      const double loss_v = loss.item<double>();
      if (!std::isfinite(loss_v)) throw DataError("training diverged: loss is " + std::to_string(loss_v));
      (loss * (st.scaler.enabled ? st.scaler.scale : 1.0) / opt.accum_iter).backward();
      const bool boundary = (it + 1) % opt.accum_iter == 0;
      if (boundary) {
        std::vector<torch::Tensor> grads = flat.gradients();
        dist.average(grads);
        bool step_ok = true;
        if (st.scaler.enabled) {
          bool inf = false;
          for (auto& g : grads) {
            g.div_(st.scaler.scale);
            if (!torch::isfinite(g).all().item<bool>()) inf = true;
          }
          step_ok = st.scaler.update(inf);
        }
        if (step_ok) flat.step();
        flat.zero_grad();
        ++st.global_step;
      }
      st.epoch_loss_sum += loss_v;
      ++st.epoch_loss_count;
      ++st.step_in_epoch;
      ++done_here;
      if (st.first_loss < 0) st.first_loss = loss_v;
      const double dt = seconds_since(t_step);
      if (++steps_here > 20) step_times.push_back(dt);
      t_step = Clock::now();
      // The ranks' mean, so that every rank sees the same schedule.
      st.train_seconds += by_time && dist.world_size() > 1 ? dist.sum(dt) / dist.world_size() : dt;

      const double el = seconds_since(t_epoch);
      const double sps = double(done_here) * batch.size * dist.world_size() / std::max(el, 1e-9);
      const double lr = static_cast<torch::optim::AdamWOptions&>(optim.param_groups()[0].options()).lr();
      log.write({{"type", "step"}, {"epoch", epoch}, {"step", it}, {"global_step", st.global_step},
                 {"loss", loss_v}, {"lr", lr}, {"samples_per_s", sps},
                 {"train_seconds", trained_before}});
      if (main && !opt.quiet) {
        // By time: the budget left; by epochs: the steps left at this epoch's pace.
        const double left_steps = double(steps_per_epoch - size_t(st.step_in_epoch)) +
                                  double(opt.epochs - epoch - 1) * double(steps_per_epoch);
        const double eta = by_time ? std::max(0.0, opt.budget_minutes * 60 - st.train_seconds)
                                   : el / double(done_here) * left_steps;
        const std::string of_epochs = by_time ? "" : "/" + std::to_string(opt.epochs);
        progress.update(strprintf("epoch %d%s  step %lld/%zu  loss %.4f  lr %.2e  %.1f samples/s  %s %s", epoch + 1,
                                  of_epochs.c_str(), (long long)st.step_in_epoch, steps_per_epoch, loss_v, lr, sps,
                                  by_time ? "left" : "ETA", fmt_duration(eta).c_str()));
      }
      // The budget ends the run like a last epoch (validation, checkpoints).
      if (boundary && budget_spent()) {
        spent = true;
        break;
      }
      const bool out_of_time = opt.max_minutes > 0 && seconds_since(t_start) > opt.max_minutes * 60;
      const bool out_of_steps = opt.max_steps > 0 && st.global_step >= opt.max_steps;
      // Every rank must agree to stop, or the next collective would hang.
      const double want = dist.sum((g_stop || out_of_time || out_of_steps) ? 1.0 : 0.0);
      if (want > 0 && boundary) {
        stop = true;
        res.interrupted = g_stop;
        break;
      }
    }
    const bool epoch_done = !stop;
    const double train_loss = st.epoch_loss_count ? st.epoch_loss_sum / double(st.epoch_loss_count) : 0.0;
    progress.finish();
    if (epoch_done) {
      res.last_loss = train_loss;
      if (res.epochs_done == 0 && st.epoch == 0) res.first_loss = train_loss;
      nlohmann::json ej = {{"type", "epoch"}, {"epoch", epoch}, {"train_loss", train_loss},
                           {"global_step", st.global_step}, {"seconds", seconds_since(t_epoch)}};
      const bool last = epoch + 1 == opt.epochs || spent;
      bool improved = false;
      if (val_set && opt.eval_every > 0 && ((epoch + 1) % opt.eval_every == 0 || last)) {
        ValResult v = main ? validate(net, *val_set, opt, device) : ValResult{};
        ej["val_loss"] = v.loss;
        ej["val_mae_m"] = v.mae_m;
        if (v.full) {
          ej["val_chamfer_m2"] = v.chamfer;
          ej["val_iou"] = v.iou;
        }
        res.last_val_mae_m = v.mae_m;
        if (main) {
          improved = st.best_val_mae_m < 0 || v.mae_m < st.best_val_mae_m;
          if (improved) st.best_val_mae_m = v.mae_m;
          std::fprintf(stderr, "epoch %d: train loss %.4f  val loss %.4f  val MAE %.3f m%s\n", epoch + 1, train_loss,
                       v.loss, v.mae_m,
                       v.full ? (", CD " + std::to_string(v.chamfer) + " m2, IoU " + std::to_string(v.iou)).c_str()
                              : "");
        }
      }
      log.write(ej);
      // The state now describes the start of the next epoch.
      ++st.epoch;
      st.step_in_epoch = 0;
      st.rng_state = torch::Tensor();
      st.finished = last;
      if ((opt.save_every > 0 && (epoch + 1) % opt.save_every == 0) || last) {
        save("checkpoint-" + std::to_string(epoch) + ".pth");
        if (opt.keep_checkpoints > 0 && main) {
          const int old = epoch - opt.keep_checkpoints * opt.save_every;
          if (old >= 0) fs::remove(fs::path(opt.out) / ("checkpoint-" + std::to_string(old) + ".pth"));
        }
      }
      res.last_checkpoint = save("last.pth");
      if (improved) res.best_checkpoint = save("best.pth");
      res.epochs_done++;
    } else {
      {
        auto g = at::detail::getDefaultCPUGenerator();
        std::lock_guard<std::mutex> lock(g.mutex());
        st.rng_state = g.get_state();
      }
      // The mean of the steps this partial epoch ran, not 0.
      if (st.epoch_loss_count > 0) res.last_loss = train_loss;
      res.last_checkpoint = save("last.pth");
      if (main) std::fprintf(stderr, "stopped at epoch %d step %lld; saved %s\n", epoch + 1,
                             (long long)st.step_in_epoch, res.last_checkpoint.c_str());
    }
  }
  dist.barrier();
  res.steps = st.global_step;
  res.finished = st.finished;
  res.train_seconds = st.train_seconds;
  if (!step_times.empty()) {
    // The median: a few steps stalled by another process do not move it.
    std::nth_element(step_times.begin(), step_times.begin() + step_times.size() / 2, step_times.end());
    res.step_seconds = step_times[step_times.size() / 2];
  }
  res.best_val_mae_m = st.best_val_mae_m;
  if (res.first_loss == 0) res.first_loss = st.first_loss;
  if (main && res.best_checkpoint.empty() && fs::exists(fs::path(opt.out) / "best.pth"))
    res.best_checkpoint = (fs::path(opt.out) / "best.pth").string();
  return res;
}

}  // namespace tulip
