// Write a file so that readers never see a half-written one: the bytes go to
// a file without a name in the target's folder, linked in once complete (a
// killed process leaves nothing), or to a temporary name renamed over it.
// A folder written whole or not at all: StagedFolder.
#pragma once
#include <chrono>
#include <cstddef>
#include <filesystem>
#include <functional>
#include <ostream>
#include <string>
#include <vector>

namespace tulip {

// When a written file's bytes must be on disk. Now: before the rename, so
// the file survives a crash once write_atomic returns. Deferred: the
// kernel's writeback is started but not waited for; only for files in a
// StagedFolder, whose commit makes them durable together (an fsync a file
// costs the writer more than encoding it).
enum class Durability { Now, Deferred };

// Calls `fill` with a stream in memory, then writes its bytes to an unnamed
// file in the folder of `path` (O_TMPFILE), fsyncs it (Durability::Now) and
// links it in as `path` when that is free, else as "<path>.tmp-<pid>-<n>"
// renamed over `path`. Where the filesystem has no unnamed files, the bytes
// go to that temporary name instead. Any exception (or a stream failure)
// leaves no temporary and propagates as DataError naming `path`.
void write_atomic(const std::string& path, const std::function<void(std::ostream&)>& fill,
                  Durability durability = Durability::Now);

// A piece of the bytes to write; the memory is the caller's.
struct ByteSpan {
  const void* data = nullptr;
  size_t size = 0;
};

// Same for pieces written one after another, straight from the caller's
// memory (one gather write, no copy into a stream or a joined buffer).
void write_atomic(const std::string& path, const std::vector<ByteSpan>& parts,
                  Durability durability = Durability::Now);

// Same for a whole byte buffer.
void write_atomic(const std::string& path, const std::string& bytes, Durability durability = Durability::Now);

// A folder output whose files appear only complete and on disk: they are
// written into a hidden folder (with Durability::Deferred), and commit()
// syncs those written since the last one (one journal commit for all, not
// one a file) and moves them on: into `target`, or into a second hidden
// folder that publish() renames to `target`. The hidden folders are inside
// `target` when that is a folder to add to (".partial-<host>-<pid>"), else
// beside it (".<name>.partial-<host>-<pid>"): the same filesystem either
// way, so moving is renaming. Destroyed unpublished, it removes the hidden
// folders with what is in them; those of a killed process are removed by
// the next StagedFolder of the same target on that host. One StagedFolder
// per target at a time in a process. Files may be written from several
// threads, but not while a commit or the publish runs.
class StagedFolder {
 public:
  enum class Reveal {
    AtPublish,           // all at once: a new `target` is the hidden folder renamed
    AtPublishReplacing,  // the same, in place of what `target` held
    AtEachCommit,        // each commit moves its files into `target` (a long run's appear as it goes)
  };
  StagedFolder(const std::filesystem::path& target, Reveal reveal);  // creates the hidden folder(s)
  ~StagedFolder();
  StagedFolder(const StagedFolder&) = delete;
  StagedFolder& operator=(const StagedFolder&) = delete;

  // Where to write `name` before it is committed.
  std::string file(const std::string& name) const { return (incoming_ / name).string(); }
  const std::filesystem::path& target() const { return target_; }
  // DataError naming what could not be synced or moved.
  void commit();
  // commit() once `seconds` have passed since the last one (or the start),
  // so that syncing keeps up with a long run a batch at a time.
  void commit_if_due(double seconds = 0.25);
  // The last commit, all files in `target` (created when missing), and the
  // hidden folders gone.
  void publish();

 private:
  std::filesystem::path target_;
  Reveal reveal_;
  std::filesystem::path ready_;     // where commits move files: target_, or the folder published as it
  std::filesystem::path incoming_;  // where files are written
  bool published_ = false;
  std::chrono::steady_clock::time_point last_commit_;
};

// Removes the temporaries write_atomic left in `dir` ("<name>.tmp-<pid>-<n>")
// when its process was killed mid-write (on filesystems without unnamed
// files, or between link and rename): those of processes that are gone,
// and those of this process's pid (an earlier process had it, as in
// containers), so call it before this process writes into `dir`.
void remove_abandoned_temporaries(const std::filesystem::path& dir);

// Read a whole file; DataError naming the path when it cannot be read.
std::string read_file(const std::string& path);

}  // namespace tulip
