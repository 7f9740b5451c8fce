#include "util/stop_signal.h"

#include <unistd.h>

#include <atomic>
#include <csignal>

namespace tulip {
namespace {
std::atomic<bool> g_stop{false};
std::atomic<bool> g_signalled{false};

// The first signal asks the run to stop; a second one (the user who will not
// wait for the work in hand) ends the process as the signal would have.
// Only async-signal-safe calls here.
void on_signal(int sig) {
  if (g_signalled.exchange(true)) {
    std::signal(sig, SIG_DFL);
    std::raise(sig);
    return;
  }
  g_stop = true;
  static const char note[] = "\nstopping after the work in hand (signal again to quit at once)\n";
  const ssize_t ignored = ::write(STDERR_FILENO, note, sizeof note - 1);
  (void)ignored;
}
}  // namespace

void install_stop_handlers() {
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
}
bool stop_requested() { return g_stop; }
void request_stop() { g_stop = true; }

}  // namespace tulip
