// `tulip bench upsample` runs whole: scans of both kinds and a capture (the
// simulated HDL-64E one, or the user's) through the paths `tulip upsample` takes.
#include <gtest/gtest.h>

#include <string>

#include "tests/support/cli.h"
#include "tests/support/scratch.h"

using tulip::testing::CliRun;
using tulip::testing::Scratch;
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

TEST(CliBench, UpsampleOfAnOusterProfileKeepsWholeRowsOfItsFrames) {
  // Ouster-like files hold every pixel row by row (staggered): the sparse
  // scans keep rows 0, 4, ... of the frame, which the reader places by index.
  Scratch dir;
  ASSERT_EQ(tulip_cli("simulate --profile os1-64 --out " + dir / "data" + " --train 1 --val 1").code, 0);
  const CliRun t = tulip_cli("train --data " + dir / "data" + " --profile os1-64 --embed-dim 8 --heads 1 1 1 1 --out " +
                             dir / "run" + " --epochs 1 --batch 1 --warmup-epochs 0 --eval-every 0 --quiet");
  ASSERT_EQ(t.code, 0) << t.out;
  const CliRun r = tulip_cli("bench upsample --checkpoint " + dir / "run/last.pth" +
                             " --profile os1-64 --frames 2 --rounds 1 --batch 2");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("16-ring scans"), std::string::npos) << r.out;
  const size_t first = r.out.find("rows: point order");
  ASSERT_NE(first, std::string::npos) << r.out;
  EXPECT_NE(r.out.find("rows: point order", first + 1), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("HDL-64E capture"), std::string::npos) << r.out;  // not this sensor's kind
}

TEST(CliBench, UpsampleByDefaultRunsEightBatchesOfFrames) {
  // A few batches would measure the queues filling and draining, not the overlap.
  const CliRun r = tulip_cli("bench upsample --rounds 1 --batch 3");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("upsample: 24 simulated kitti scans"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("(26 turns of simulated"), std::string::npos) << r.out;  // the capture: 2 turns more
}
