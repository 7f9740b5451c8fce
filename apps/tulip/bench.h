// `tulip bench <target>`: each bench/*.cpp registers its target, a Command
// like any subcommand's, in a registry of its own.
#pragma once
#include <utility>
#include <vector>

#include "apps/tulip/command.h"

namespace tulip::cli {

std::vector<Command>& bench_registry();

struct BenchRegistrar {
  explicit BenchRegistrar(Command c) { bench_registry().push_back(std::move(c)); }
};

}  // namespace tulip::cli
