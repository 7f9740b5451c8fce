// Running the tulip binary (TULIP_BINARY) from the tests: a command line to
// completion with its output, or a child process to signal and wait for.
#pragma once
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

extern char** environ;

namespace tulip::testing {

struct CliRun {
  int code;
  std::string out;  // stdout + stderr
};

// A shell command's exit code (-1 when killed) and stdout.
inline CliRun run_shell(const std::string& cmd) {
  FILE* p = ::popen(cmd.c_str(), "r");
  CliRun r{-1, ""};
  if (!p) return r;
  char buf[4096];
  for (size_t n; (n = std::fread(buf, 1, sizeof buf, p)) > 0;) r.out.append(buf, n);
  const int st = ::pclose(p);
  r.code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

// `args` through the shell (quoting, redirections allowed).
inline CliRun tulip_cli(const std::string& args) { return run_shell(std::string(TULIP_BINARY) + " " + args + " 2>&1"); }

// The same with stdout and stderr apart (stderr goes through `err_file`).
struct CliStreams {
  int code;
  std::string out, err;
};
inline CliStreams tulip_cli_streams(const std::string& args, const std::string& err_file) {
  const CliRun r = run_shell(std::string(TULIP_BINARY) + " " + args + " 2>" + err_file);
  std::ifstream in(err_file, std::ios::binary);
  return {r.code, r.out, std::string(std::istreambuf_iterator<char>(in), {})};
}

// Starts TULIP_BINARY with `args` (no shell), output into `log`; returns the pid.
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

// The exit code, or 128 + the signal that ended it.
inline int wait_exit(pid_t pid) {
  int status = 0;
  ::waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

// A pid no process has: a child's, once it has exited and been reaped.
inline pid_t gone_pid() {
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  ::waitpid(child, nullptr, 0);
  return child;
}

inline int run_tulip(const std::vector<std::string>& args, const std::string& log) {
  return wait_exit(spawn_tulip(args, log));
}

}  // namespace tulip::testing
