// One progress line for long work. On a terminal it is redrawn in place;
// into a file or a pipe it becomes a plain line every few seconds, so logs
// stay small and readable.
#pragma once
#include <chrono>
#include <cstdio>
#include <string>

namespace tulip {

class Progress {
 public:
  // `interval_s`: at most one line this often when not on a terminal.
  explicit Progress(std::FILE* out = stderr, double interval_s = 5.0);
  ~Progress();
  // The current state; shown now on a terminal, else when the interval has passed.
  void update(const std::string& text);
  // Ends the line: the last state is always shown.
  void finish();

 private:
  std::FILE* out_;
  bool tty_;
  double interval_s_;
  std::chrono::steady_clock::time_point last_;
  bool printed_ = false, pending_ = false, open_ = false;
  std::string text_;
};

// printf-style formatting into a std::string (for Progress::update).
std::string strprintf(const char* fmt, ...) __attribute__((format(printf, 1, 2)));

}  // namespace tulip
