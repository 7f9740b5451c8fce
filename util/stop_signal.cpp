#include "util/stop_signal.h"

#include <atomic>
#include <csignal>

namespace tulip {
namespace {
std::atomic<bool> g_stop{false};
void on_signal(int) { g_stop = true; }
}  // namespace

void install_stop_handlers() {
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
}
bool stop_requested() { return g_stop; }
void request_stop() { g_stop = true; }

}  // namespace tulip
