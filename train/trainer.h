// The training loop of the reference (docs/reference.md, Training) on a reference-layout dataset:
// AdamW with the reference's groups, per-iteration warmup + cosine, gradient
// accumulation, AMP with loss scaling on CUDA, data parallel over c10d,
// atomic checkpoints and exact resume.
#pragma once
#include <cstdint>
#include <functional>
#include <string>

#include "lidar/profile.h"
#include "model/networks.h"
#include "train/distributed.h"

namespace tulip {

struct TrainOptions {
  std::string data;             // dataset root (reference layout or CARLA tree)
  std::string low_data;         // optional separate low-res root
  std::string out;              // run folder
  SensorProfile profile;        // high-res profile
  NetworkSpec model;            // which network and its architecture (a TULIP ModelConfig converts)
  std::string model_name;       // preset name or config path, for the log
  int factor = 4;               // vertical upsampling (input = rows 0, f, 2f, ...)
  int epochs = 600;
  int batch = 8;                // per process
  int accum_iter = 1;
  double lr = 5e-4;
  double min_lr = 0.0;
  double warmup_epochs = 60;
  double weight_decay = 0.01;
  int crop_width = 0;
  bool roll = false;
  uint64_t seed = 0;
  std::string device = "cpu";
  bool amp = true;              // fp16 autocast + loss scaling on CUDA
  bool cpu_amp = false;         // bf16 autocast on the CPU, fp32 master weights
  int workers = 2;
  int threads = 0;              // intra-op threads per process during the run (0 = default); the caller's come back after
  int eval_every = 1;           // validation every K epochs (0 = never)
  int save_every = 1;           // checkpoint-<epoch>.pth every K epochs
  int keep_checkpoints = 0;     // 0 = keep all checkpoint-<epoch>.pth
  std::string resume;           // run folder (or .pth) to continue from
  // Start from this checkpoint's weights (fine-tuning): new optimizer and
  // schedule; its state dict must match `model` exactly (DataError listing
  // the differences otherwise). A resumed run carries its own weights.
  std::string init;
  // Schedule by training time instead of epochs: warmup over warmup_minutes,
  // then the half cosine down to min_lr at budget_minutes of training, where
  // the run ends (epochs is then only an upper bound). Trained time is kept in
  // the checkpoint, so a resumed run spends what is left. 0 = by epochs.
  double budget_minutes = 0;
  double warmup_minutes = 0;
  double max_minutes = 0;       // stop (and save) after this wall time, 0 = no limit
  int64_t max_steps = 0;        // stop after this many optimizer steps in total, 0 = no limit
  int val_frames = 0;           // validate on the first N val frames, 0 = all
  bool quiet = false;
};

struct TrainResult {
  int epochs_done = 0;
  int64_t steps = 0;
  double first_loss = 0, last_loss = 0;  // mean train loss of the first / last (possibly partial) epoch
  double best_val_mae_m = 0;             // official-protocol MAE of the best epoch
  double last_val_mae_m = 0;
  bool interrupted = false;              // stopped by SIGINT/SIGTERM (after saving)
  bool finished = false;                 // the schedule ran to its end (epochs or budget)
  double train_seconds = 0;              // training wall time of the run so far, resumes included
  double step_seconds = 0;               // median wall time of a step (data included) after this
                                         // call's first 20, which allocate; 0 when fewer ran
  std::string last_checkpoint, best_checkpoint;
};

// Runs the loop on this process's rank of `dist`. Only rank 0 writes. A stop
// request (util/stop_signal.h) ends the loop after the current step: it
// saves and returns with `interrupted`.
TrainResult train(const TrainOptions& opt, Distributed& dist);

}  // namespace tulip
