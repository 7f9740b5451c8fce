#include "util/atomic_file.h"

#include <fcntl.h>
#include <limits.h>
#include <sys/stat.h>
#include <sys/uio.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <sstream>

#include "util/error.h"

namespace tulip {

namespace {
std::atomic<int> counter{0};

std::string temp_name(const std::string& path) {
  return path + ".tmp-" + std::to_string(::getpid()) + "-" + std::to_string(counter++);
}

// fsync of a file or folder; false with errno set when it fails.
bool fsync_path(const std::string& p) {
  const int fd = ::open(p.c_str(), O_RDONLY);
  if (fd < 0) return false;
  const bool ok = ::fsync(fd) == 0;
  const int err = errno;
  ::close(fd);
  errno = err;
  return ok;
}

std::string parent_of(const std::string& path) {
  const auto slash = path.find_last_of('/');
  return slash == std::string::npos ? "." : slash == 0 ? "/" : path.substr(0, slash);
}

// All of `parts` to `fd`: writev may write less than asked (signals, the
// 2 GiB cap per call), so it goes on from where the last call stopped.
bool write_all(int fd, const std::vector<ByteSpan>& parts) {
  std::vector<iovec> v;
  for (const ByteSpan& p : parts)
    if (p.size) v.push_back({const_cast<void*>(p.data), p.size});
  size_t first = 0;
  while (first < v.size()) {
    const int count = int(std::min<size_t>(v.size() - first, IOV_MAX));
    const ssize_t n = ::writev(fd, &v[first], count);
    if (n < 0 && errno == EINTR) continue;
    if (n == 0) errno = EIO;  // a regular file takes at least a byte of a write
    if (n <= 0) return false;
    for (size_t left = size_t(n); left > 0;) {
      const size_t take = std::min(left, v[first].iov_len);
      v[first].iov_base = static_cast<char*>(v[first].iov_base) + take;
      v[first].iov_len -= take;
      left -= take;
      if (v[first].iov_len == 0) ++first;
    }
  }
  return true;
}
}  // namespace

// The stream's bytes go through the gather writer: one way to write a file
// atomically. (Nothing is created when `fill` throws.)
void write_atomic(const std::string& path, const std::function<void(std::ostream&)>& fill) {
  std::ostringstream out;
  fill(out);
  if (!out) throw file_error(path, "write failed: the stream reported an error");
  const std::string bytes = out.str();
  write_atomic(path, bytes);
}

void write_atomic(const std::string& path, const std::vector<ByteSpan>& parts) {
  const std::string tmp = temp_name(path);
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);
  if (fd < 0) throw file_error(path, std::string("cannot open for writing: ") + std::strerror(errno));
  std::string failed;  // the first step that failed, with errno's reason
  auto note = [&](const char* what) {
    if (failed.empty()) failed = what + std::string(std::strerror(errno));
  };
  if (!write_all(fd, parts)) note("write failed: ");
  else if (::fsync(fd) != 0) note("write failed on fsync: ");  // on disk before the rename makes it the file
  if (::close(fd) != 0) note("write failed on close: ");
  if (failed.empty() && std::rename(tmp.c_str(), path.c_str()) != 0) note("cannot rename temporary file: ");
  if (!failed.empty()) {
    std::remove(tmp.c_str());
    throw file_error(path, failed);
  }
  fsync_path(parent_of(path));  // the rename itself; best effort (some filesystems refuse)
}

void write_atomic(const std::string& path, const std::string& bytes) {
  write_atomic(path, std::vector<ByteSpan>{{bytes.data(), bytes.size()}});
}

// One read of the whole file into a string sized by fstat (a stream's
// rdbuf copy costs about 5 ns a byte); pipes and other files of unknown size
// are read in chunks.
std::string read_file(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw file_error(path, std::string("cannot open: ") + std::strerror(errno));
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  struct stat st {};
  if (::fstat(fd, &st) != 0) throw file_error(path, std::string("cannot stat: ") + std::strerror(errno));
  if (S_ISDIR(st.st_mode)) throw file_error(path, "is a folder, not a file");
  // One byte more than the size, so the read that finds the end needs no growth.
  std::string s(S_ISREG(st.st_mode) ? size_t(st.st_size) + 1 : size_t(65536), '\0');
  size_t used = 0;
  for (;;) {
    if (used == s.size()) s.resize(2 * s.size());
    const ssize_t n = ::read(fd, &s[used], s.size() - used);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) throw file_error(path, std::string("read failed: ") + std::strerror(errno));
    if (n == 0) break;
    used += size_t(n);
  }
  s.resize(used);
  return s;
}

}  // namespace tulip
