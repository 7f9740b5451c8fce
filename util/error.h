// Error types shared by the library and the CLI.
// DataError: a file or its contents are wrong (CLI exit 1).
// UsageError: the caller asked for something impossible (CLI exit 2).
#pragma once
#include <stdexcept>
#include <string>

namespace tulip {

struct DataError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// An output that already holds data, which the caller did not allow to be
// replaced (the CLI names its --force).
struct OutputExists : UsageError {
  using UsageError::UsageError;
};

// The user stopped the run (SIGINT or SIGTERM, util/stop_signal.h); the CLI
// exits 130, as a shell does for a process ended by SIGINT.
struct Interrupted : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// "path: message", the form every file error takes.
inline DataError file_error(const std::string& path, const std::string& msg) {
  return DataError(path + ": " + msg);
}

}  // namespace tulip
