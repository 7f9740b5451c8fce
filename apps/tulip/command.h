// Subcommand registry: each apps/tulip/cmd_*.cpp registers itself with a
// static Registrar, so adding a command touches no other file.
#pragma once
#include <CLI/CLI.hpp>
#include <functional>
#include <string>
#include <vector>

namespace tulip::cli {

struct Command {
  std::string name;
  std::string help;  // one line for `tulip --help`
  // Adds options to `sub` and returns the function that runs the command
  // (return value = exit code). Errors: throw DataError (1) / UsageError (2).
  std::function<std::function<int()>(CLI::App& sub)> setup;
};

std::vector<Command>& registry();

// The process's command line (argv[0..argc)), for commands that re-run themselves.
std::vector<std::string>& original_args();

struct Registrar {
  explicit Registrar(Command c) { registry().push_back(std::move(c)); }
};

}  // namespace tulip::cli
