// Training checkpoints: the reference's {model, optimizer, epoch, scaler,
// args} (so its code and Python's torch.load read them) plus what tulip needs
// to resume exactly (step within the epoch, RNG state, best score).
#pragma once
#include <torch/torch.h>

#include <string>

#include "model/network.h"
#include "train/trainer.h"

namespace tulip {

// torch.cuda.amp.GradScaler's dynamic loss scaling (its defaults).
struct LossScaler {
  bool enabled = false;
  double scale = 65536.0;
  double growth_factor = 2.0, backoff_factor = 0.5;
  int64_t growth_interval = 2000, growth_tracker = 0;

  // After unscaling: false when the gradients overflowed (skip the step).
  bool update(bool found_inf);
};

struct TrainState {
  int epoch = 0;               // epoch the run is in (resume starts here)
  int64_t step_in_epoch = 0;   // micro-steps of `epoch` already done
  int64_t global_step = 0;     // optimizer steps so far
  double best_val_mae_m = -1;  // < 0: none yet
  double epoch_loss_sum = 0;   // running sums of the unfinished epoch
  int64_t epoch_loss_count = 0;
  double first_loss = -1;
  double train_seconds = 0;    // wall time of the training steps so far (the budget's clock)
  bool finished = false;       // the schedule ran to its end
  torch::Tensor rng_state;     // CPU generator state at the save
  LossScaler scaler;
};

void save_train_checkpoint(const std::string& path, Network& net, torch::optim::AdamW& optimizer,
                           const TrainState& state, const TrainOptions& opt);

// Restores net, optimizer and state from `path` (a .pth, or a run folder:
// its last.pth). DataError naming the file on anything wrong.
void load_train_checkpoint(const std::string& path, Network& net, torch::optim::AdamW& optimizer,
                           TrainState& state);

// The checkpoint file a --resume argument names.
std::string resume_path(const std::string& arg);

}  // namespace tulip
