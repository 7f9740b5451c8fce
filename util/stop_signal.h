// SIGINT / SIGTERM as a request to stop: long runs (training; upsample,
// convert, prepare and simulate writing folders; eval over a split) check it
// between steps, finish or drop what they hold and return, instead of dying
// with their output half-written or their work lost.
#pragma once

namespace tulip {

// Installs handlers for SIGINT and SIGTERM that set the request (and say so
// on stderr); a second signal ends the process at once.
void install_stop_handlers();
bool stop_requested();
void request_stop();

}  // namespace tulip
