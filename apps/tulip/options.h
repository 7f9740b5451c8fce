// Options of the commands that run a model, declared once (the others are in shared_options.h).
#pragma once
#include <CLI/CLI.hpp>
#include <iostream>
#include <string>
#include <vector>

#include "infer/fast_tulip.h"
#include "infer/kernels/gemm.h"
#include "infer/upsampler.h"
#include "apps/tulip/shared_options.h"
#include "util/error.h"

namespace tulip::cli {

// --amp on the CPU (bf16 autocast of training): its products go through
// oneDNN, which needs AVX-512 for bf16 (and emulates it there without
// AVX512_BF16 or AMX). UsageError where it cannot run; a note where emulated.
inline void check_cpu_bf16() {
  if (!kernels::bf16_supported())
    throw UsageError("--amp on the CPU needs AVX-512 for bf16 (this CPU dispatches to " + kernels::cpu_isa() +
                     "); run without --amp");
  if (!kernels::bf16_native())
    std::cerr << "note: this CPU has no native bf16 (" << kernels::cpu_isa()
              << "): --amp emulates it and is likely slower than fp32\n";
}

// --precision auto|fp32|bf16 of the network's GEMMs (infer/fast_tulip.h).
inline CLI::Option* add_precision(CLI::App& app, Precision& p) {
  return app
      .add_option_function<std::string>(
          "--precision", [&p](const std::string& s) { p = parse_precision(s); },
          "Network GEMMs: fp32, or bf16 with fp32 accumulation (CPU); auto = bf16 where the CPU has native bf16 "
          "(AVX512_BF16 or AMX), else fp32")
      ->check(CLI::IsMember({"auto", "fp32", "bf16"}))
      ->default_str("auto");
}

// The model and how it runs, shared by `upsample` and `eval` (a "Model"
// section of their --help): --checkpoint --config --mc --mc-batch --seed
// --threshold --device --precision.
inline void add_model_options(CLI::App& app, UpsamplerOptions& o) {
  const std::string g = "Model";
  add_checkpoint(app, o.checkpoint, "the model shipped for --profile")->group(g);
  add_config(app, o.config)->group(g);
  app.add_option("--mc", o.mc_passes,
                 "Monte-Carlo dropout passes (0 = one plain forward). Dropout AND drop path sample in every pass, "
                 "so a model trained with dropout rates 0 still varies through drop path; with drop_path_rate 0 "
                 "too, sigma = 0 and every pixel is kept")
      ->capture_default_str()
      ->group(g);
  app.add_option("--mc-batch", o.mc_batch, "MC passes per network call (bounds the memory)")
      ->capture_default_str()
      ->group(g);
  app.add_option("--seed", o.seed, "MC sampling seed, set again for every frame: the same input, model and seed give "
                                   "the same output")
      ->capture_default_str()
      ->group(g);
  app.add_option("--threshold", o.threshold,
                 "MC rule lambda: a pixel is dropped where sigma >= lambda * mean (default: the profile's, 0.03 "
                 "kitti/carla, 0.0005 durlar)")
      ->group(g);
  add_device(app, o.device)->group(g);
  add_precision(app, o.precision)->group(g);
  app.add_option_function<std::vector<int>>(
         "--high", [&o](const std::vector<int>& v) { o.rows = v[0], o.cols = v[1]; },
         "Output H W other than the model's: ILN answers any size (e.g. 128 2048 from a 64-row model); "
         "other models upsample to the size they were trained for")
      ->expected(2)
      ->group(g);
}

}  // namespace tulip::cli
