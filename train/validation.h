// The network scored on the validation split during training: the training
// loss and the official protocol's metrics of eval/ (whole scans), or only the
// MAE when training on crops (a crop breaks the azimuth geometry).
#pragma once
#include <torch/torch.h>

#include <cstddef>

#include "data/dataset.h"
#include "model/network.h"
#include "train/trainer.h"

namespace tulip {

struct ValResult {
  double loss = 0, mae_m = 0, chamfer = 0, iou = 0;  // means over the frames
  bool full = false;                                 // chamfer and IoU were scored
  size_t frames = 0;
};

// The first opt.val_frames frames of `val` (all when 0), in batches of opt.batch.
ValResult validate(Network& net, const Dataset& val, const TrainOptions& opt, const torch::Device& device);

}  // namespace tulip
