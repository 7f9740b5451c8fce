#include <algorithm>
#include <map>

#include "apps/tulip/bench.h"
#include "apps/tulip/command.h"

namespace tulip::cli {

std::vector<Command>& bench_registry() {
  static std::vector<Command> r;
  return r;
}

namespace cmd_bench {  // named per file: the CLI is a unity build
Registrar reg({"bench", "Built-in benchmarks (lidar, sim, metrics, infer, upsample, train, all)", [](CLI::App& app) {
                 auto runners = std::make_shared<std::map<CLI::App*, std::function<int()>>>();
                 auto& benches = bench_registry();
                 std::sort(benches.begin(), benches.end(), [](auto& a, auto& b) { return a.name < b.name; });
                 for (auto& b : benches) {
                   CLI::App* sub = app.add_subcommand(b.name, b.help);
                   (*runners)[sub] = b.setup(*sub);
                 }
                 CLI::App* all = app.add_subcommand("all", "Run every benchmark with its defaults");
                 app.require_subcommand(1);
                 return std::function<int()>([&app, all, runners]() {
                   int rc = 0;
                   for (auto* sub : app.get_subcommands()) {
                     if (sub == all) {
                       for (auto& [s, run] : *runners) rc |= run();
                     } else {
                       rc |= runners->at(sub)();
                     }
                   }
                   return rc;
                 });
               }});
}  // namespace cmd_bench
}  // namespace tulip::cli
