// tulip: one binary, one subcommand per job (llama.cpp style).
#include <algorithm>
#include <iostream>
#include <map>

#include "apps/tulip/command.h"
#include "model/device.h"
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

int main(int argc, char** argv) {
  using namespace tulip;
  cli::original_args().assign(argv, argv + argc);
  keep_freed_memory();
  configure_threads();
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
  } catch (const std::exception& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 1;
  }
  return 2;
}
