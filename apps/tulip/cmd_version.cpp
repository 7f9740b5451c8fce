#include <iostream>

#include "apps/tulip/command.h"

namespace cmd_version {  // named per file: the CLI is a unity build
tulip::cli::Registrar reg({"version", "Print the version",
                           [](CLI::App&) -> std::function<int()> {
                             return [] {
                               std::cout << "tulip " << TULIP_VERSION << "\n";
                               return 0;
                             };
                           }});
}  // namespace cmd_version
