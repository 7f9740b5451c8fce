// `tulip bench upsample` runs whole: scans of both kinds and a capture (the
// simulated HDL-64E one, or the user's) through the paths `tulip upsample` takes.
#include <gtest/gtest.h>

#include <string>

#include "tests/support/cli.h"

using tulip::testing::CliRun;
using tulip::testing::tulip_cli;

TEST(CliBench, UpsampleMeasuresScansAndASimulatedCapture) {
  // 2 frames: a capture of 4 turns from 0 degrees, each one complete.
  const CliRun r = tulip_cli("bench upsample --frames 2 --rounds 1 --batch 2");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("16-ring scans"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("64-ring scans"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("a simulated HDL-64E capture"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("4 complete frames"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("tulip upsample "), std::string::npos) << r.out;
}

TEST(CliBench, UpsampleOfACaptureNeedsItsSensorBeforeAnyWork) {
  const CliRun r = tulip_cli("bench upsample --frames 1 --rounds 1 --capture x.pcap");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("--meta"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("16-ring scans"), std::string::npos) << r.out;
}
