// `tulip` runs the commands that need no LibTorch itself, without loading
// it, and hands every other command line to tulip-torch unchanged.
#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "tests/support/cli.h"
#include "tests/support/scratch.h"

using tulip::testing::CliRun;
using tulip::testing::run_shell;
using tulip::testing::tulip_cli;

namespace {

// The command's output and the shared libraries the dynamic loader opened (glibc's LD_DEBUG).
CliRun traced(const std::string& args) {
  return run_shell("LD_DEBUG=libs " + std::string(TULIP_BINARY) + " " + args + " 2>&1");
}

bool loaded_libtorch(const CliRun& r) { return r.out.find("libtorch_cpu") != std::string::npos; }

}  // namespace

TEST(CliFront, CommandsWithoutLibTorchStartWithoutIt) {
  for (const std::string args : {"convert --help", "metrics --help", "simulate --help", "prepare --help",
                                 "realism --help", "version", "--version"}) {
    const CliRun r = traced(args);
    EXPECT_EQ(r.code, 0) << args << "\n" << r.out;
    EXPECT_FALSE(loaded_libtorch(r)) << args;
  }
  EXPECT_NE(tulip_cli("version").out.find("tulip " TULIP_VERSION), std::string::npos);
}

TEST(CliFront, OtherCommandLinesRunInTulipTorchAsGiven) {
  const CliRun info = traced("info --preset tulip_base --low 16 1024 --high 64 1024");
  EXPECT_EQ(info.code, 0) << info.out;
  EXPECT_TRUE(loaded_libtorch(info));
  EXPECT_NE(info.out.find("multiply-adds"), std::string::npos) << info.out;
  // Exit codes and messages come back as they are, under the name it was run by.
  const CliRun bad = tulip_cli("upsample --input a.bin --out b.ply --no-such-option");
  EXPECT_EQ(bad.code, 2) << bad.out;
  EXPECT_NE(bad.out.find("--no-such-option"), std::string::npos) << bad.out;
  const CliRun help = tulip_cli("--help");
  EXPECT_EQ(help.code, 0);
  for (const char* cmd : {"convert", "upsample", "train", "bench"}) EXPECT_NE(help.out.find(cmd), std::string::npos) << cmd;
  EXPECT_NE(help.out.find(std::string("Usage: ") + TULIP_BINARY), std::string::npos) << help.out;
  EXPECT_EQ(tulip_cli("").code, 2);  // no command: usage, as before
}

// Without tulip-torch beside it, what needs LibTorch is a clear error.
TEST(CliFront, AloneItSaysWhatIsMissing) {
  tulip::testing::Scratch dir;
  const std::string alone = dir / "tulip";
  std::filesystem::copy_file(TULIP_BINARY, alone);
  EXPECT_EQ(run_shell(alone + " convert --help").code, 0);
  const CliRun r = run_shell(alone + " info --preset tulip_base 2>&1");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("cannot run " + (dir / "tulip-torch")), std::string::npos) << r.out;
}
