// Runs the tulip binary (TULIP_BINARY) with a command line; the CLI tests share it.
#pragma once
#include <sys/wait.h>

#include <cstdio>
#include <string>

struct CliRun {
  int code;
  std::string out;  // stdout + stderr
};

inline CliRun tulip_cli(const std::string& args) {
  const std::string cmd = std::string(TULIP_BINARY) + " " + args + " 2>&1";
  FILE* p = ::popen(cmd.c_str(), "r");
  CliRun r{-1, ""};
  if (!p) return r;
  char buf[4096];
  for (size_t n; (n = std::fread(buf, 1, sizeof buf, p)) > 0;) r.out.append(buf, n);
  const int st = ::pclose(p);
  r.code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}
