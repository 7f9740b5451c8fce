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
}  // namespace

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

void write_atomic(const std::string& path, const std::vector<ByteSpan>& parts, Durability durability) {
  const std::string tmp = temp_name(path);
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);
  if (fd < 0) throw file_error(path, std::string("cannot open for writing: ") + std::strerror(errno));
  std::string failed;  // the first step that failed, with errno's reason
  auto note = [&](const char* what) {
    if (failed.empty()) failed = what + std::string(std::strerror(errno));
  };
  const bool now = durability == Durability::Now;
  if (!write_all(fd, parts)) note("write failed: ");
  else if (now && ::fsync(fd) != 0) note("write failed on fsync: ");  // on disk before the rename makes it the file
  else if (!now) start_writeback(fd);
  if (::close(fd) != 0) note("write failed on close: ");
  if (failed.empty() && std::rename(tmp.c_str(), path.c_str()) != 0) note("cannot rename temporary file: ");
  if (!failed.empty()) {
    std::remove(tmp.c_str());
    throw file_error(path, failed);
  }
  if (now) fsync_path(parent_of(path));  // the rename itself; best effort (some filesystems refuse)
}

void write_atomic(const std::string& path, const std::string& bytes, Durability durability) {
  write_atomic(path, std::vector<ByteSpan>{{bytes.data(), bytes.size()}}, durability);
}

namespace {
std::filesystem::path staging_path(const std::filesystem::path& target, StagedFolder::Reveal reveal) {
  const std::string pid = std::to_string(::getpid());
  std::error_code ec;
  if (reveal != StagedFolder::Reveal::AtPublishReplacing && std::filesystem::is_directory(target, ec))
    return target / (".partial-" + pid);
  return target.parent_path() / ("." + target.filename().string() + ".partial-" + pid);
}
}  // namespace

StagedFolder::StagedFolder(const std::filesystem::path& target, Reveal reveal)
    : target_(target), staging_(staging_path(target, reveal)), reveal_(reveal), last_commit_(std::chrono::steady_clock::now()) {
  std::error_code ec;
  std::filesystem::create_directories(staging_, ec);
  if (ec) throw file_error(target_.string(), "cannot create the folder " + staging_.string() + ": " + ec.message());
}

StagedFolder::~StagedFolder() {
  std::error_code ec;
  if (!published_) std::filesystem::remove_all(staging_, ec);
}

// fsync of each file not synced before (an fsync of a clean file still costs
// a system call or three), then of the hidden folder.
void StagedFolder::sync_new_files() {
  std::vector<std::string> fresh;
  for (const auto& e : std::filesystem::directory_iterator(staging_)) {
    const std::string name = e.path().filename().string();
    if (e.is_regular_file() && !std::binary_search(synced_.begin(), synced_.end(), name)) fresh.push_back(name);
  }
  for (const std::string& name : fresh)
    if (!fsync_path((staging_ / name).string()))
      throw file_error((staging_ / name).string(), std::string("write failed on fsync: ") + std::strerror(errno));
  if (!fsync_path(staging_.string()))
    throw file_error(staging_.string(), std::string("cannot sync the folder: ") + std::strerror(errno));
  synced_.insert(synced_.end(), fresh.begin(), fresh.end());
  std::sort(synced_.begin(), synced_.end());
}

void StagedFolder::move_into_target() {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::exists(target_, ec)) {
    fs::create_directory(target_, ec);
    if (ec) throw file_error(target_.string(), "cannot create the folder: " + ec.message());
  } else if (!fs::is_directory(target_, ec)) {
    throw file_error(target_.string(), "exists and is not a folder");
  }
  for (const std::string& name : synced_) {
    fs::rename(staging_ / name, target_ / name, ec);
    if (ec) throw file_error((target_ / name).string(), "cannot move it here from " + staging_.string() + ": " + ec.message());
  }
  synced_.clear();
  fsync_path(target_.string());  // the renames; best effort, as for files
}

void StagedFolder::commit() try {
  sync_new_files();
  if (reveal_ == Reveal::AtEachCommit) move_into_target();
  last_commit_ = std::chrono::steady_clock::now();
} catch (const std::filesystem::filesystem_error& e) {
  throw file_error(target_.string(), std::string("cannot commit the files: ") + e.what());
}

void StagedFolder::commit_if_due(double seconds) {
  if (std::chrono::duration<double>(std::chrono::steady_clock::now() - last_commit_).count() >= seconds) commit();
}

void StagedFolder::publish() try {
  sync_new_files();
  std::error_code ec;
  if (reveal_ == Reveal::AtPublishReplacing) std::filesystem::remove_all(target_);
  if (reveal_ != Reveal::AtEachCommit && !std::filesystem::exists(target_, ec)) {
    std::filesystem::rename(staging_, target_, ec);
    if (ec) throw file_error(target_.string(), "cannot move " + staging_.string() + " here: " + ec.message());
  } else {
    move_into_target();
    std::filesystem::remove(staging_, ec);
  }
  published_ = true;
  fsync_path(parent_of(staging_.string()));  // the hidden folder's rename or removal
} catch (const std::filesystem::filesystem_error& e) {
  throw file_error(target_.string(), std::string("cannot publish the folder: ") + e.what());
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
