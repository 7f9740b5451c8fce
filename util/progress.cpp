#include "util/progress.h"

#include <unistd.h>

#include <cstdarg>
#include <vector>

namespace tulip {

Progress::Progress(std::FILE* out, double interval_s)
    : out_(out), tty_(::isatty(::fileno(out)) == 1), interval_s_(interval_s), last_(std::chrono::steady_clock::now()) {}

Progress::~Progress() { finish(); }

void Progress::update(const std::string& text) {
  text_ = text;
  pending_ = true;
  if (tty_) {
    std::fprintf(out_, "\r%s   ", text_.c_str());
    std::fflush(out_);
    open_ = true;
    pending_ = false;
    return;
  }
  const auto now = std::chrono::steady_clock::now();
  if (printed_ && std::chrono::duration<double>(now - last_).count() < interval_s_) return;
  std::fprintf(out_, "%s\n", text_.c_str());
  std::fflush(out_);
  last_ = now;
  printed_ = true;
  pending_ = false;
}

void Progress::finish() {
  if (tty_) {
    if (open_) std::fprintf(out_, "\n");
  } else if (pending_) {
    std::fprintf(out_, "%s\n", text_.c_str());
  }
  std::fflush(out_);
  open_ = pending_ = false;
}

std::string strprintf(const char* fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  va_list copy;
  va_copy(copy, ap);
  const int n = std::vsnprintf(nullptr, 0, fmt, copy);
  va_end(copy);
  std::vector<char> buf(size_t(n > 0 ? n : 0) + 1);
  std::vsnprintf(buf.data(), buf.size(), fmt, ap);
  va_end(ap);
  return std::string(buf.data(), size_t(n > 0 ? n : 0));
}

}  // namespace tulip
