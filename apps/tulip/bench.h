// `tulip bench <target>`: each bench/*.cpp registers its targets here.
#pragma once
#include <functional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

namespace tulip::cli {

struct Bench {
  std::string name;
  std::string help;
  // Adds the target's own options to `sub`; returns the runner (exit code).
  std::function<std::function<int()>(CLI::App& sub)> setup;
};

std::vector<Bench>& bench_registry();

struct BenchRegistrar {
  explicit BenchRegistrar(Bench b) { bench_registry().push_back(std::move(b)); }
};

}  // namespace tulip::cli
