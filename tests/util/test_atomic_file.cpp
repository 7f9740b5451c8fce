// read_file, write_atomic and StagedFolder (util/atomic_file.h): every byte
// back, from regular files of any size and from pipes; folders and missing
// files are errors naming the path; a staged folder appears whole or not at all.
#include <gtest/gtest.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <set>
#include <string>
#include <thread>

#include "tests/support/cli.h"
#include "tests/support/files.h"
#include "tests/support/scratch.h"
#include "util/atomic_file.h"
#include "util/error.h"

using namespace tulip;
using tulip::testing::Scratch;
namespace fs = std::filesystem;

namespace {

std::string bytes_of(size_t n) {
  std::string s(n, '\0');
  for (size_t i = 0; i < n; ++i) s[i] = char((i * 131 + 7) % 251);
  return s;
}

size_t entries(const fs::path& dir) {
  return size_t(std::distance(fs::directory_iterator(dir), fs::directory_iterator()));
}

// The hidden folders StagedFolder leaves in `dir` (none once it is done).
size_t staging_left(const fs::path& dir) {
  size_t n = 0;
  for (const auto& e : fs::directory_iterator(dir)) n += e.path().filename().string().find(".partial-") != std::string::npos;
  return n;
}

// The hidden folder a StagedFolder of `target` uses, up to its pid
// (".partial-<host>-" inside a folder, ".<name>.partial-<host>-" beside).
std::string staging_prefix(const fs::path& target, StagedFolder::Reveal reveal) {
  StagedFolder probe(target, reveal);
  fs::path hidden = fs::path(probe.file("x")).parent_path();
  if (reveal != StagedFolder::Reveal::AtEachCommit) hidden = hidden.parent_path();  // files go to hidden/.incoming
  const std::string name = hidden.filename().string(), pid = std::to_string(::getpid());
  EXPECT_EQ(name.substr(name.size() - pid.size()), pid) << name;
  return name.substr(0, name.size() - pid.size());
}

void put(const fs::path& file, const std::string& bytes) {
  fs::create_directories(file.parent_path());
  write_atomic(file.string(), bytes);
}

}  // namespace

TEST(ReadFile, GivesEveryByteOfFilesOfAnySize) {
  Scratch dir;
  for (size_t n : {size_t(0), size_t(1), size_t(4095), size_t(65536), size_t(3) << 20}) {
    const std::string path = dir / ("f" + std::to_string(n)), want = bytes_of(n);
    write_atomic(path, want);
    EXPECT_EQ(read_file(path), want) << n << " bytes";
  }
}

TEST(ReadFile, ReadsPipesOfUnknownSize) {
  Scratch dir;
  const std::string path = dir / "fifo";
  ASSERT_EQ(::mkfifo(path.c_str(), 0600), 0);
  const std::string want = bytes_of(300000);  // several chunks
  std::thread writer([&] {
    FILE* f = std::fopen(path.c_str(), "wb");
    if (!f) return;
    std::fwrite(want.data(), 1, want.size(), f);
    std::fclose(f);
  });
  const std::string got = read_file(path);
  writer.join();
  EXPECT_EQ(got.size(), want.size());
  EXPECT_TRUE(got == want);
}

TEST(ReadFile, FoldersAndMissingFilesAreErrorsNamingThePath) {
  Scratch dir;
  for (const std::string& p : {dir.str(), dir / "missing.bin"}) {
    try {
      read_file(p);
      ADD_FAILURE() << p << " was read";
    } catch (const DataError& e) {
      EXPECT_NE(std::string(e.what()).find(p), std::string::npos) << e.what();
    }
  }
}

TEST(WriteAtomic, WritesPiecesInOrderStraightFromTheirMemory) {
  // More pieces than one gather write takes (IOV_MAX is 1024), empty ones
  // among them, and one of several MiB.
  const std::string big = bytes_of(size_t(5) << 20);
  std::vector<std::string> small;
  for (size_t i = 0; i < 3000; ++i) small.push_back(bytes_of(i % 7).substr(0, i % 5));
  std::vector<ByteSpan> parts;
  std::string want;
  for (size_t i = 0; i < small.size(); ++i) {
    parts.push_back({small[i].data(), small[i].size()});
    want += small[i];
    if (i == 1500) {
      parts.push_back({big.data(), big.size()});
      want += big;
    }
  }
  Scratch dir;
  const std::string path = dir / "out.bin";
  write_atomic(path, parts);
  EXPECT_TRUE(read_file(path) == want);
  write_atomic(path, std::vector<ByteSpan>{});  // nothing: an empty file replaces it
  EXPECT_EQ(read_file(path), "");
  EXPECT_EQ(dir.count(), 1u);  // no temporaries
  const std::string nowhere = dir / "no/such/dir/out.bin";
  try {
    write_atomic(nowhere, parts);
    ADD_FAILURE() << nowhere << " was written";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find(nowhere + ": cannot open for writing"), std::string::npos) << e.what();
  }
}

// Whether `dir`'s filesystem makes files without a name (O_TMPFILE).
bool has_unnamed_files(const fs::path& dir) {
  const int fd = ::open(dir.c_str(), O_TMPFILE | O_WRONLY | O_CLOEXEC, 0600);
  if (fd >= 0) ::close(fd);
  return fd >= 0;
}

// A process killed while it writes: every file under its own name is whole,
// and where the filesystem has unnamed files nothing else is left (new names
// are linked in only once written); elsewhere what is left is a temporary
// the next run removes.
TEST(WriteAtomic, AProcessKilledWhileWritingLeavesOnlyWholeFiles) {
  Scratch dir;
  const std::string bytes = bytes_of(size_t(16) << 20);
  auto name = [&](int i) { return dir / ("f" + std::to_string(i) + ".bin"); };
  const pid_t child = ::fork();
  if (child == 0) {
    try {
      for (int i = 0;; ++i) {
        write_atomic(name(i), bytes, Durability::Deferred);
        if (i >= 2) std::remove(name(i - 2).c_str());
      }
    } catch (...) {
      ::_exit(1);
    }
  }
  ASSERT_GT(child, 0);
  for (int waited = 0; dir.count() < 2 && waited < 2000; ++waited)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  ::kill(child, SIGKILL);
  int status = 0;
  ::waitpid(child, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status)) << "the writer stopped by itself";
  if (!has_unnamed_files(dir.path())) remove_abandoned_temporaries(dir.path());
  size_t whole = 0;
  for (const std::string& f : tulip::testing::names_in(dir.path())) {
    EXPECT_TRUE(f.size() > 5 && f[0] == 'f' && f.substr(f.size() - 4) == ".bin" &&
                f.find(".tmp-") == std::string::npos) << f;
    EXPECT_EQ(fs::file_size(dir.path() / f), bytes.size()) << f;
    ++whole;
  }
  EXPECT_GE(whole, 1u);
}

TEST(StagedFolder, RevealedAtPublishANewTargetAppearsWhole) {
  Scratch scratch;
  const fs::path& dir = scratch.path();
  const fs::path target = dir / "frames";
  const std::string a = bytes_of(70000), b = bytes_of(3);
  {
    StagedFolder staged(target, StagedFolder::Reveal::AtPublish);
    EXPECT_EQ(staged.target(), target);
    write_atomic(staged.file("000000.bin"), a, Durability::Deferred);
    staged.commit();  // synced, still hidden
    write_atomic(staged.file("000001.bin"), std::vector<ByteSpan>{{b.data(), 1}, {b.data() + 1, 2}},
                 Durability::Deferred);
    staged.commit_if_due(0);
    EXPECT_FALSE(fs::exists(target));
    EXPECT_EQ(staging_left(dir), 1u);
    staged.publish();
  }
  ASSERT_TRUE(fs::is_directory(target));
  EXPECT_EQ(entries(target), 2u);  // no temporaries
  EXPECT_TRUE(read_file((target / "000000.bin").string()) == a);
  EXPECT_EQ(read_file((target / "000001.bin").string()), b);
  EXPECT_EQ(entries(dir), 1u);  // the hidden folder became the target
}

TEST(StagedFolder, RevealedAtEachCommitFilesAppearAsCommitted) {
  Scratch scratch;
  const fs::path& dir = scratch.path();
  fs::create_directories(dir / "out");
  StagedFolder staged(dir / "out", StagedFolder::Reveal::AtEachCommit);
  EXPECT_EQ(staging_left(dir / "out"), 1u);  // inside the existing folder: the same filesystem
  write_atomic(staged.file("a.ply"), std::string("A"), Durability::Deferred);
  write_atomic(staged.file("b.ply"), std::string("B"), Durability::Deferred);
  staged.commit_if_due(3600);  // not due: nothing moves
  EXPECT_FALSE(fs::exists(dir / "out/a.ply"));
  staged.commit();
  EXPECT_EQ(read_file((dir / "out/a.ply").string()), "A");
  EXPECT_EQ(read_file((dir / "out/b.ply").string()), "B");
  write_atomic(staged.file("c.ply"), std::string("C"), Durability::Deferred);
  EXPECT_FALSE(fs::exists(dir / "out/c.ply"));
  staged.publish();
  EXPECT_EQ(read_file((dir / "out/c.ply").string()), "C");
  EXPECT_EQ(entries(dir / "out"), 3u);  // the hidden folder is gone
  EXPECT_EQ(entries(dir), 1u);
}

TEST(StagedFolder, PublishesIntoAnExistingFolderKeepingItsOtherFiles) {
  Scratch scratch;
  const fs::path& dir = scratch.path();
  fs::create_directories(dir / "frames");
  write_atomic((dir / "frames/000000.ply").string(), std::string("old"));
  write_atomic((dir / "frames/notes.txt").string(), std::string("mine"));
  StagedFolder staged(dir / "frames", StagedFolder::Reveal::AtPublish);
  write_atomic(staged.file("000000.ply"), std::string("new"), Durability::Deferred);
  write_atomic(staged.file("000001.ply"), std::string("new too"), Durability::Deferred);
  EXPECT_EQ(read_file((dir / "frames/000000.ply").string()), "old");
  staged.publish();
  EXPECT_EQ(read_file((dir / "frames/000000.ply").string()), "new");
  EXPECT_EQ(read_file((dir / "frames/000001.ply").string()), "new too");
  EXPECT_EQ(read_file((dir / "frames/notes.txt").string()), "mine");
  EXPECT_EQ(staging_left(dir), 0u);
  EXPECT_EQ(staging_left(dir / "frames"), 0u);
}

TEST(StagedFolder, RevealedReplacingTheOldFolderHoldsOnlyTheNewFiles) {
  Scratch scratch;
  const fs::path& dir = scratch.path();
  fs::create_directories(dir / "train");
  write_atomic((dir / "train/00000000.npy").string(), std::string("old"));
  write_atomic((dir / "train/00000001.npy").string(), std::string("old too"));
  StagedFolder staged(dir / "train", StagedFolder::Reveal::AtPublishReplacing);
  EXPECT_EQ(staging_left(dir), 1u);  // beside the folder it replaces
  write_atomic(staged.file("00000000.npy"), std::string("new"), Durability::Deferred);
  EXPECT_EQ(read_file((dir / "train/00000001.npy").string()), "old too");  // untouched until published
  staged.publish();
  EXPECT_EQ(entries(dir / "train"), 1u);
  EXPECT_EQ(read_file((dir / "train/00000000.npy").string()), "new");
  EXPECT_EQ(entries(dir), 1u);
}

TEST(StagedFolder, LeavesNothingWhenNotPublishedOrWhenTheTargetIsAFile) {
  Scratch scratch;
  const fs::path& dir = scratch.path();
  {
    StagedFolder staged(dir / "frames", StagedFolder::Reveal::AtPublish);
    write_atomic(staged.file("000000.npy"), bytes_of(1000), Durability::Deferred);
    staged.commit();
    // the work failed here: never published
  }
  EXPECT_EQ(entries(dir), 0u);
  write_atomic((dir / "taken").string(), std::string("a file"));
  {
    StagedFolder staged(dir / "taken", StagedFolder::Reveal::AtEachCommit);
    write_atomic(staged.file("000000.npy"), bytes_of(10), Durability::Deferred);
    try {
      staged.publish();
      ADD_FAILURE() << "published over a file";
    } catch (const DataError& e) {
      EXPECT_NE(std::string(e.what()).find((dir / "taken").string() + ": exists and is not a folder"),
                std::string::npos)
          << e.what();
    }
  }
  EXPECT_EQ(read_file((dir / "taken").string()), "a file");
  EXPECT_EQ(staging_left(dir), 0u);
}

// A run killed outright (SIGKILL, the OOM killer) leaves its hidden folder;
// the next run on the same target removes it, and one left by an earlier
// process with this one's pid, but not a running process's.
TEST(StagedFolder, RemovesTheStagingOfKilledRunsOnly) {
  Scratch scratch;
  const fs::path& dir = scratch.path();
  const fs::path out = dir / "out";
  fs::create_directories(out);
  const std::string inside = staging_prefix(out, StagedFolder::Reveal::AtEachCommit);
  const std::string dead = std::to_string(tulip::testing::gone_pid()), running = std::to_string(::getppid());
  put(out / (inside + dead) / "a.ply", "killed");
  put(out / (inside + std::to_string(::getpid())) / "old.ply", "an earlier process of this pid");
  put(out / (inside + running) / "b.ply", "running");
  put(out / (".partial-elsewhere-" + dead) / "c.ply", "another host's");
  {
    StagedFolder staged(out, StagedFolder::Reveal::AtEachCommit);
    write_atomic(staged.file("new.ply"), std::string("new"), Durability::Deferred);
    EXPECT_FALSE(fs::exists(out / (inside + dead)));
    staged.publish();
  }
  EXPECT_EQ(read_file((out / "new.ply").string()), "new");
  EXPECT_FALSE(fs::exists(out / "old.ply"));
  EXPECT_EQ(read_file((out / (inside + running) / "b.ply").string()), "running");
  EXPECT_EQ(read_file((out / (".partial-elsewhere-" + dead) / "c.ply").string()), "another host's");
  EXPECT_EQ(entries(out), 3u);

  const fs::path frames = dir / "frames";  // not there yet: staged beside it
  const std::string beside = staging_prefix(frames, StagedFolder::Reveal::AtPublish);
  EXPECT_EQ(beside.rfind(".frames.partial-", 0), 0u) << beside;
  put(dir / (beside + dead) / ".incoming/000000.ply", "killed");
  {
    StagedFolder staged(frames, StagedFolder::Reveal::AtPublish);
    write_atomic(staged.file("000000.ply"), std::string("new"), Durability::Deferred);
    staged.publish();
  }
  EXPECT_EQ(entries(frames), 1u);
  EXPECT_EQ(read_file((frames / "000000.ply").string()), "new");
  EXPECT_EQ(staging_left(dir), 0u);
}

// Temporaries of writes killed midway: removed when their process is gone
// or had this pid; a running process's, and other names, are left.
TEST(RemoveAbandonedTemporaries, RemovesOnlyThoseOfKilledWrites) {
  Scratch dir;
  const std::string dead = std::to_string(tulip::testing::gone_pid()), running = std::to_string(::getppid());
  const std::string own = std::to_string(::getpid());
  for (const std::string& name : {"last.pth.tmp-" + dead + "-0", "last.pth.tmp-" + own + "-3", "last.pth.tmp-" + running + "-1",
                                  std::string("last.pth"), std::string("notes.tmp-x"), "log.tmp-" + dead})
    put(dir.path() / name, "x");
  fs::create_directories(dir.path() / ("kept.tmp-" + dead + "-0"));  // a folder is not a temporary
  remove_abandoned_temporaries(dir.path());
  EXPECT_EQ(tulip::testing::names_in(dir.path()), (std::set<std::string>{"last.pth", "last.pth.tmp-" + running + "-1", "notes.tmp-x", "log.tmp-" + dead,
                                         "kept.tmp-" + dead + "-0"}));
}
