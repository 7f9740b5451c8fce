// Which checkpoints a run writes (only rank 0 writes): checkpoint-<epoch>.pth
// every save_every epochs and at the last one, the oldest dropped beyond
// keep_checkpoints; last.pth after every epoch and on a stop; best.pth when
// the validation MAE improved. Each file is written atomically.
#pragma once
#include <torch/torch.h>

#include <string>

#include "model/network.h"
#include "train/state.h"
#include "train/trainer.h"

namespace tulip {

class CheckpointPolicy {
 public:
  CheckpointPolicy(const TrainOptions& opt, bool main, Network& net, torch::optim::AdamW& optimizer,
                   const TrainState& state);

  // After `epoch` ended (the state already describes the next one).
  void end_of_epoch(int epoch, bool last, bool improved, TrainResult& result);
  // A run stopped inside an epoch: last.pth, which resumes at that step.
  void stopped(TrainResult& result);

 private:
  // The file's path; "" on ranks other than 0, which write nothing.
  std::string save(const std::string& name);

  const TrainOptions& opt_;
  bool main_;
  Network& net_;
  torch::optim::AdamW& optimizer_;
  const TrainState& state_;
};

}  // namespace tulip
