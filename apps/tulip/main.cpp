// tulip: one binary, one subcommand per job (llama.cpp style). Built twice:
// tulip-torch with every command, and the `tulip` users run (TULIP_CLI_FRONT),
// which runs the commands that need no LibTorch itself and hands the rest to
// tulip-torch beside it: LibTorch, with the ~290 libraries Debian's build of
// it loads, takes ~0.5 s to start, longer than converting a scan.
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <iostream>
#include <map>
#include <string>

#include "apps/tulip/command.h"
#ifndef TULIP_CLI_FRONT
#include "model/device.h"
#endif
#include "util/allocator.h"
#include "util/error.h"

namespace tulip::cli {
std::vector<Command>& registry() {
  static std::vector<Command> r;
  return r;
}
std::vector<std::string>& original_args() {
  static std::vector<std::string> a;
  return a;
}
}  // namespace tulip::cli

#ifdef TULIP_CLI_FRONT
namespace {

// Whether this binary runs the command line itself: one of its commands, or --version.
bool runs_here(int argc, char** argv) {
  if (argc < 2) return false;
  const std::string first = argv[1];
  if (first == "--version") return true;
  const auto& cmds = tulip::cli::registry();
  return std::any_of(cmds.begin(), cmds.end(), [&](const auto& c) { return c.name == first; });
}

// The same command line, argv[0] included, run by tulip-torch in this binary's folder.
int hand_over(char** argv) {
  char self[4096];
  const ssize_t n = ::readlink("/proc/self/exe", self, sizeof self - 1);
  std::string dir = n > 0 ? std::string(self, size_t(n)) : std::string(argv[0]);  // argv[0] without /proc
  dir = dir.substr(0, dir.find_last_of('/') + 1);
  const std::string full = dir + "tulip-torch";
  ::execv(full.c_str(), argv);
  std::cerr << "error: cannot run " << full << " (the commands that need LibTorch): " << std::strerror(errno) << "\n";
  return 2;
}

}  // namespace
#endif

int main(int argc, char** argv) {
  using namespace tulip;
#ifdef TULIP_CLI_FRONT
  if (!runs_here(argc, argv)) return hand_over(argv);
#endif
  cli::original_args().assign(argv, argv + argc);
  keep_freed_memory();
#ifndef TULIP_CLI_FRONT
  configure_threads();
#endif
  CLI::App app{"tulip: LiDAR point-cloud upsampling with the TULIP transformer (CVPR 2024)"};
  app.set_version_flag("--version", std::string("tulip ") + TULIP_VERSION);
  app.require_subcommand(1);
  app.fallthrough(false);

  auto& cmds = cli::registry();
  std::sort(cmds.begin(), cmds.end(), [](auto& a, auto& b) { return a.name < b.name; });
  std::map<CLI::App*, std::function<int()>> runners;
  for (auto& c : cmds) {
    CLI::App* sub = app.add_subcommand(c.name, c.help);
    runners[sub] = c.setup(*sub);
  }

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }
  try {
    for (auto* sub : app.get_subcommands()) return runners.at(sub)();
  } catch (const OutputExists& e) {
    std::cerr << "error: " << e.what() << "; pass --force to replace it\n";
    return 2;
  } catch (const UsageError& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 2;
  } catch (const DataError& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 1;
  } catch (const Interrupted& e) {
    std::cerr << "stopped: " << e.what() << "\n";
    return 130;
  } catch (const std::exception& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 1;
  }
  return 2;
}
