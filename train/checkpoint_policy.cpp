#include "train/checkpoint_policy.h"

#include <filesystem>

namespace fs = std::filesystem;

namespace tulip {

CheckpointPolicy::CheckpointPolicy(const TrainOptions& opt, bool main, Network& net, torch::optim::AdamW& optimizer,
                                   const TrainState& state)
    : opt_(opt), main_(main), net_(net), optimizer_(optimizer), state_(state) {}

std::string CheckpointPolicy::save(const std::string& name) {
  if (!main_) return std::string();
  const std::string path = (fs::path(opt_.out) / name).string();
  save_train_checkpoint(path, net_, optimizer_, state_, opt_);
  return path;
}

void CheckpointPolicy::end_of_epoch(int epoch, bool last, bool improved, TrainResult& result) {
  if ((opt_.save_every > 0 && (epoch + 1) % opt_.save_every == 0) || last) {
    save("checkpoint-" + std::to_string(epoch) + ".pth");
    if (opt_.keep_checkpoints > 0 && main_) {
      const int old = epoch - opt_.keep_checkpoints * opt_.save_every;
      if (old >= 0) fs::remove(fs::path(opt_.out) / ("checkpoint-" + std::to_string(old) + ".pth"));
    }
  }
  result.last_checkpoint = save("last.pth");
  if (improved) result.best_checkpoint = save("best.pth");
}

void CheckpointPolicy::stopped(TrainResult& result) { result.last_checkpoint = save("last.pth"); }

}  // namespace tulip
