// `tulip forward` and `tulip info` as a user runs them (exit codes, output files).
#include <gtest/gtest.h>

#include "tests/support/cli.h"
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>

#include "lidar/npy.h"
#include "util/atomic_file.h"
#include "tests/support/scratch.h"

using tulip::testing::CliRun;
using tulip::testing::tulip_cli;

namespace fs = std::filesystem;

namespace {

using Result = CliRun;
Result run(const std::string& args) { return tulip_cli(args); }

std::string fx(const std::string& f) { return std::string(TULIP_FIXTURES) + "/parity/tulip_small/" + f; }
std::string tmp(const std::string& name) {
  static const fs::path dir = tulip::testing::scratch("cli_model");  // one folder for the binary
  return (dir / name).string();
}

TEST(CliForward, MatchesReferenceOutput) {
  std::string out = tmp("out.npy");
  auto r = run("forward --checkpoint " + fx("checkpoint.pth") + " --input " + fx("input.npy") + " --output " + out +
               " --precision fp32");
  ASSERT_EQ(r.code, 0) << r.out;
  auto got = tulip::read_npy(out), want = tulip::read_npy(fx("output.npy"));
  ASSERT_EQ(got.shape, want.shape);
  float diff = 0;
  for (size_t i = 0; i < got.data.size(); ++i) diff = std::max(diff, std::abs(got.data[i] - want.data[i]));
  EXPECT_LE(diff, 1e-4f);
  fs::remove(out);
}

// bf16 GEMMs (where the CPU runs them): within bf16's error of the reference,
// not equal to fp32.
TEST(CliForward, Bf16StaysCloseToTheReference) {
  std::string out = tmp("bf16.npy");
  auto r = run("forward --checkpoint " + fx("checkpoint.pth") + " --input " + fx("input.npy") + " --output " + out +
               " --precision bf16");
  if (r.code == 2) {  // refused: only where this CPU has no bf16 path, and saying why
    EXPECT_NE(r.out.find("AVX-512"), std::string::npos) << r.out;
    EXPECT_FALSE(fs::exists(out));
    return;
  }
  ASSERT_EQ(r.code, 0) << r.out;
  auto got = tulip::read_npy(out), want = tulip::read_npy(fx("output.npy"));
  ASSERT_EQ(got.shape, want.shape);
  double diff = 0, scale = 0, worst = 0;
  for (size_t i = 0; i < got.data.size(); ++i) {
    diff += std::abs(got.data[i] - want.data[i]);
    scale += std::abs(want.data[i]);
    worst = std::max(worst, double(std::abs(got.data[i] - want.data[i])));
  }
  EXPECT_GT(worst, 0.0);
  EXPECT_LT(diff, 0.003 * scale);
  EXPECT_EQ(run("forward --checkpoint " + fx("checkpoint.pth") + " --input " + fx("input.npy") + " --output " + out +
                " --precision fp16").code, 2);
  fs::remove(out);
}

TEST(CliForward, BadInputsExitCodesAndNoOutput) {
  std::string out = tmp("bad.npy");
  fs::remove(out);
  // wrong input shape: data error naming the file, no output
  auto r = run("forward --checkpoint " + fx("checkpoint.pth") + " --input " + fx("output.npy") + " --output " + out);
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("output.npy"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(out));
  // an output folder that does not exist
  r = run("forward --checkpoint " + fx("checkpoint.pth") + " --input " + fx("input.npy") + " --output " +
          tmp("no/such/out.npy"));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("no/such/out.npy: its folder "), std::string::npos) << r.out;
  // corrupt checkpoint
  std::string bad = tmp("corrupt.pth");
  tulip::write_atomic(bad, tulip::read_file(fx("checkpoint.pth")).substr(0, 5000));
  r = run("forward --checkpoint " + bad + " --input " + fx("input.npy") + " --output " + out);
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find(bad), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(out));
  fs::remove(bad);
  // usage errors
  EXPECT_EQ(run("forward --input " + fx("input.npy") + " --output " + out).code, 2);
  r = run("forward --checkpoint " + fx("checkpoint.pth") + " --input " + fx("input.npy") + " --output " + out +
          " --device tpu");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_FALSE(fs::exists(out));
}

TEST(CliInfo, PresetAndCheckpoint) {
  auto r = run("info --preset tulip_base --low 16 1024 --high 64 1024");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("parameters: 27,149,076"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("encoder 3"), std::string::npos);
  EXPECT_NE(r.out.find("multiply-adds per image"), std::string::npos);
  r = run("info --checkpoint " + fx("checkpoint.pth"));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("parameters: 1,710,900"), std::string::npos) << r.out;
  r = run("info --preset tulip_base --low 16 1000 --high 64 1000");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("768 or 1024"), std::string::npos) << r.out;
  EXPECT_EQ(run("info --preset nope --low 16 1024 --high 64 1024").code, 2);
  EXPECT_EQ(run("info").code, 2);
  r = run("info --help");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("swin_unet"), std::string::npos);
  EXPECT_NE(r.out.find("three stages"), std::string::npos);
}

}  // namespace
