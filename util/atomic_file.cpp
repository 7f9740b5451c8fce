#include "util/atomic_file.h"

#include <fcntl.h>
#include <limits.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/uio.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <sstream>
#include <utility>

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

// Hands the file's dirty pages to writeback now, so that a later fsync has
// little left to wait for and the disk works while the writer goes on.
void start_writeback(int fd) {
#ifdef __linux__
  ::sync_file_range(fd, 0, 0, SYNC_FILE_RANGE_WRITE);
#else
  (void)fd;
#endif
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

// Writes `parts` to `fd` and hands them to the disk as asked; the first
// failure with errno's reason, or "".
std::string write_out(int fd, const std::vector<ByteSpan>& parts, bool now) {
  if (!write_all(fd, parts)) return std::string("write failed: ") + std::strerror(errno);
  if (now && ::fsync(fd) != 0) return std::string("write failed on fsync: ") + std::strerror(errno);
  if (!now) start_writeback(fd);
  return "";
}

enum class Named { AsPath, AsTemporary, No };

// The bytes in a file without a name (O_TMPFILE) that is linked into the
// folder only once complete, so that a process killed while writing leaves
// nothing: as `path` itself when that is free, else as `tmp`. No where the
// filesystem has no such files or the link is refused (nothing was made).
Named write_unnamed(const std::string& path, const std::string& tmp, const std::vector<ByteSpan>& parts, bool now) {
#if defined(__linux__) && defined(O_TMPFILE)
  const int fd = ::open(parent_of(path).c_str(), O_TMPFILE | O_WRONLY | O_CLOEXEC, 0666);
  if (fd < 0) return Named::No;
  std::string failed = write_out(fd, parts, now);
  Named named = Named::No;
  // /proc/self/fd links without the capability AT_EMPTY_PATH needs.
  const std::string self = "/proc/self/fd/" + std::to_string(fd);
  auto link_as = [&](const std::string& name) {
    return ::linkat(AT_FDCWD, self.c_str(), AT_FDCWD, name.c_str(), AT_SYMLINK_FOLLOW) == 0;
  };
  if (failed.empty()) named = link_as(path) ? Named::AsPath : errno == EEXIST && link_as(tmp) ? Named::AsTemporary : Named::No;
  if (::close(fd) != 0 && failed.empty()) failed = std::string("write failed on close: ") + std::strerror(errno);
  if (failed.empty()) return named;
  if (named != Named::No) std::remove((named == Named::AsPath ? path : tmp).c_str());
  throw file_error(path, failed);
#else
  (void)path, (void)tmp, (void)parts, (void)now;
  return Named::No;
#endif
}

// The same through a named temporary (what a kill leaves behind:
// remove_abandoned_temporaries).
void write_named(const std::string& path, const std::string& tmp, const std::vector<ByteSpan>& parts, bool now) {
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);
  if (fd < 0) throw file_error(path, std::string("cannot open for writing: ") + std::strerror(errno));
  std::string failed = write_out(fd, parts, now);
  if (::close(fd) != 0 && failed.empty()) failed = std::string("write failed on close: ") + std::strerror(errno);
  if (failed.empty()) return;
  std::remove(tmp.c_str());
  throw file_error(path, failed);
}
}  // namespace

void write_atomic(const std::string& path, const std::vector<ByteSpan>& parts, Durability durability) {
  const std::string tmp = temp_name(path);
  const bool now = durability == Durability::Now;
  Named named = write_unnamed(path, tmp, parts, now);
  if (named == Named::No) write_named(path, tmp, parts, now), named = Named::AsTemporary;
  if (named == Named::AsTemporary && std::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    std::remove(tmp.c_str());
    throw file_error(path, "cannot rename temporary file: " + why);
  }
  if (now) fsync_path(parent_of(path));  // the link or rename itself; best effort (some filesystems refuse)
}

// The stream's bytes go through the gather writer: one way to write a file
// atomically. (Nothing is created when `fill` throws.)
void write_atomic(const std::string& path, const std::function<void(std::ostream&)>& fill,
                  Durability durability) {
  std::ostringstream out;
  fill(out);
  if (!out) throw file_error(path, "write failed: the stream reported an error");
  const std::string bytes = out.str();
  write_atomic(path, bytes, durability);
}

void write_atomic(const std::string& path, const std::string& bytes, Durability durability) {
  write_atomic(path, std::vector<ByteSpan>{{bytes.data(), bytes.size()}}, durability);
}

namespace {
namespace fs = std::filesystem;

// This host's name as it may stand in a file name.
std::string host_tag() {
  char h[256] = {};
  if (::gethostname(h, sizeof h - 1) != 0 || !h[0]) return "host";
  std::string s(h);
  for (char& c : s)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '-' && c != '_') c = '_';
  return s.substr(0, 64);
}

// Where the hidden folder goes and its name up to the pid: inside a target
// folder to add to, else beside the target.
std::pair<fs::path, std::string> staging_place(const fs::path& target, StagedFolder::Reveal reveal) {
  std::error_code ec;
  const std::string tag = ".partial-" + host_tag() + "-";
  if (reveal != StagedFolder::Reveal::AtPublishReplacing && fs::is_directory(target, ec)) return {target, tag};
  return {target.parent_path(), "." + target.filename().string() + tag};
}

// Whether `digits` name a process that left its files behind: one gone
// (SIGKILL, the OOM killer: no destructor ran), or an earlier one with this
// process's pid (containers reuse pids). A running process's are its own.
bool abandoned_by(const std::string& digits) {
  if (digits.empty() || digits.size() > 9 || digits.find_first_not_of("0123456789") != std::string::npos) return false;
  const pid_t pid = pid_t(std::stol(digits));
  return pid == ::getpid() || (::kill(pid, 0) != 0 && errno == ESRCH);
}

using OwnerFn = std::function<std::string(const fs::directory_entry&)>;

// Each entry of `dir` that `owner` maps to the digits of an abandoning pid
// ("" for entries that are not of the kind), with what it holds.
void remove_abandoned_entries(const fs::path& dir, const OwnerFn& owner) {
  std::vector<fs::path> gone;
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec))
    if (abandoned_by(owner(*it))) gone.push_back(it->path());
  for (const fs::path& p : gone) fs::remove_all(p, ec);
}

// Hidden folders of `prefix` + pid: they hold only files never committed.
void remove_abandoned(const fs::path& dir, const std::string& prefix) {
  remove_abandoned_entries(dir, [&](const fs::directory_entry& e) {
    const std::string name = e.path().filename().string();
    std::error_code ec;
    return name.compare(0, prefix.size(), prefix) == 0 && e.is_directory(ec) ? name.substr(prefix.size()) : std::string();
  });
}

// `dir` itself, made when missing (its parent exists); DataError otherwise.
void need_folder(const fs::path& dir) {
  std::error_code ec;
  if (fs::is_directory(dir, ec)) return;
  if (fs::exists(dir, ec)) throw file_error(dir.string(), "exists and is not a folder");
  fs::create_directory(dir, ec);
  if (ec) throw file_error(dir.string(), "cannot create the folder: " + ec.message());
}

// Every regular file of `from` renamed into `to`, then `to` synced (best
// effort, as for files).
void move_files(const fs::path& from, const fs::path& to) {
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(from)) {
    if (!e.is_regular_file()) continue;
    fs::rename(e.path(), to / e.path().filename(), ec);
    if (ec)
      throw file_error((to / e.path().filename()).string(), "cannot move it here from " + from.string() + ": " + ec.message());
  }
  fsync_path(to.string());
}
}  // namespace

StagedFolder::StagedFolder(const fs::path& target, Reveal reveal)
    : target_(target), reveal_(reveal), last_commit_(std::chrono::steady_clock::now()) {
  const auto [dir, prefix] = staging_place(target, reveal);
  remove_abandoned(dir, prefix);
  const fs::path hidden = dir / (prefix + std::to_string(::getpid()));
  ready_ = reveal == Reveal::AtEachCommit ? target : hidden;
  incoming_ = reveal == Reveal::AtEachCommit ? hidden : hidden / ".incoming";
  std::error_code ec;
  fs::create_directories(incoming_, ec);
  if (ec) throw file_error(target_.string(), "cannot create the folder " + incoming_.string() + ": " + ec.message());
}

StagedFolder::~StagedFolder() {
  std::error_code ec;
  if (published_) return;
  fs::remove_all(incoming_, ec);
  if (reveal_ != Reveal::AtEachCommit) fs::remove_all(ready_, ec);
}

// The files written since the last commit are all in incoming_: an fsync
// each, all before any rename (the first commits the journal for all of
// them; a rename between two fsyncs would make the next one commit again),
// then renamed on.
void StagedFolder::commit() try {
  for (const auto& e : fs::directory_iterator(incoming_))
    if (e.is_regular_file() && !fsync_path(e.path().string()))
      throw file_error(e.path().string(), std::string("write failed on fsync: ") + std::strerror(errno));
  need_folder(ready_);
  move_files(incoming_, ready_);
  last_commit_ = std::chrono::steady_clock::now();
} catch (const fs::filesystem_error& e) {
  throw file_error(target_.string(), std::string("cannot commit the files: ") + e.what());
}

void StagedFolder::commit_if_due(double seconds) {
  if (std::chrono::duration<double>(std::chrono::steady_clock::now() - last_commit_).count() >= seconds) commit();
}

void StagedFolder::publish() try {
  commit();
  std::error_code ec;
  fs::remove(incoming_, ec);
  if (reveal_ != Reveal::AtEachCommit) {
    if (reveal_ == Reveal::AtPublishReplacing) fs::remove_all(target_);
    if (!fs::exists(target_, ec)) {
      fs::rename(ready_, target_, ec);
      if (ec) throw file_error(target_.string(), "cannot move " + ready_.string() + " here: " + ec.message());
    } else {
      need_folder(target_);
      move_files(ready_, target_);
      fs::remove(ready_, ec);
    }
  }
  published_ = true;
  fsync_path(parent_of(target_.string()));  // the hidden folder's rename or removal
} catch (const fs::filesystem_error& e) {
  throw file_error(target_.string(), std::string("cannot publish the folder: ") + e.what());
}

void remove_abandoned_temporaries(const fs::path& dir) {
  remove_abandoned_entries(dir, [](const fs::directory_entry& e) {
    const std::string name = e.path().filename().string();
    const size_t tag = name.rfind(".tmp-");
    std::error_code ec;
    if (tag == std::string::npos || !e.is_regular_file(ec)) return std::string();
    const std::string rest = name.substr(tag + 5);  // <pid>-<n>
    const size_t dash = rest.find('-');
    if (dash == std::string::npos || dash + 1 == rest.size() ||
        rest.find_first_not_of("0123456789", dash + 1) != std::string::npos)
      return std::string();
    return rest.substr(0, dash);
  });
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
