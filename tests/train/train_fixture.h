// Shared pieces of the training tests: a small simulated dataset, a tiny
// model config, and running `tulip train` as a child process.
#pragma once
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "lidar/profile.h"
#include "model/config.h"
#include "sim/dataset.h"
#include "util/atomic_file.h"

extern char** environ;

namespace tulip::testing {

namespace fs = std::filesystem;

// Scratch folders of this test process, removed when it exits.
inline fs::path remove_at_exit(const fs::path& p) {
  struct Folders {
    std::vector<fs::path> paths;
    ~Folders() {
      std::error_code ec;
      for (const auto& q : paths) fs::remove_all(q, ec);
    }
  };
  static Folders folders;
  folders.paths.push_back(p);
  return p;
}

inline fs::path scratch(const std::string& name) {
  fs::path p = remove_at_exit(fs::temp_directory_path() / ("tulip_train_" + name + "_" + std::to_string(::getpid())));
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

// Simulated kitti scans, made once per test binary.
inline std::string small_dataset(int train = 8, int val = 2) {
  static std::string root;
  if (!root.empty()) return root;
  fs::path p = remove_at_exit(fs::temp_directory_path() / ("tulip_train_data_" + std::to_string(::getpid())));
  fs::remove_all(p);
  DatasetSpec spec;
  spec.out_dir = p.string();
  spec.profile = builtin_profile("kitti");
  spec.scene = default_scene_config(spec.profile);
  spec.train = train;
  spec.val = val;
  spec.seed = 11;
  simulate_dataset(spec);
  root = p.string();
  return root;
}

// 16x128 -> 64x128 (a width crop of kitti), two stages, no randomness.
inline std::string tiny_config(const fs::path& dir, double drop_path = 0.0) {
  ModelConfig c = preset("tulip_base", {16, 128}, {64, 128});
  c.embed_dim = 8;
  c.depths = {2, 2};
  c.num_heads = {1, 2};
  c.drop_path_rate = drop_path;
  const std::string p = (dir / "tiny.json").string();
  write_atomic(p, config_to_json(c).dump(1));
  return p;
}

// Starts TULIP_BINARY with `args`; returns the pid.
inline pid_t spawn_tulip(const std::vector<std::string>& args, const std::string& log) {
  std::vector<std::string> all = {TULIP_BINARY};
  all.insert(all.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : all) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&fa, 1, 2);
  pid_t pid = -1;
  posix_spawn(&pid, argv[0], &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  return pid;
}

inline int wait_exit(pid_t pid) {
  int status = 0;
  ::waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

inline int run_tulip(const std::vector<std::string>& args, const std::string& log) {
  return wait_exit(spawn_tulip(args, log));
}

inline std::string slurp(const std::string& p) {
  std::ifstream in(p);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

}  // namespace tulip::testing
