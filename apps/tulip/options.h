// Options that several commands share, declared once.
#pragma once
#include <CLI/CLI.hpp>
#include <string>

#include "infer/fast_tulip.h"

namespace tulip::cli {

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

}  // namespace tulip::cli
