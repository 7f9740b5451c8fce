// `tulip convert CAPTURE.pcap ...` through the binary: one frame, a folder of
// frames, and failures that leave nothing behind.
#include <gtest/gtest.h>

#include <filesystem>

#include "lidar/formats/capture.h"
#include "lidar/npy.h"
#include "lidar/profile.h"
#include "lidar/projection.h"
#include "lidar/scan_io.h"
#include "tests/support/cli.h"
#include "tests/lidar/capture_test_util.h"
#include "tests/lidar/lidar_test_util.h"

using tulip::testing::CliRun;
using tulip::testing::tulip_cli;

using namespace tulip;
using namespace tulip::testing;
namespace fs = std::filesystem;

namespace {

// Frames 3 (from its middle), 4 and 5 of a small RNG15_RFL8_NIR8 sensor.
void write_ouster_capture(const Scratch& dir, const OusterSpec& s) {
  write_bytes(dir / "meta.json", ouster_meta_json(s, MetaLayout::Flat));
  PcapBuilder b;
  for (int frame = 3; frame <= 5; ++frame)
    for (int c0 = frame == 3 ? s.W / 2 : 0; c0 < s.W; c0 += s.cpp)
      b.datagram(ouster_packet(s, frame, c0, [&](int r, int c) { return ouster_scene(s.profile, frame, r, c); }), 7502,
                 1000);
  write_bytes(dir / "cap.pcap", b.bytes);
}

std::vector<CaptureFrame> decoded(const Scratch& dir) {
  CaptureOptions o;
  o.ouster_metadata = dir / "meta.json";
  std::vector<CaptureFrame> frames;
  read_capture(dir / "cap.pcap", o, [&](CaptureFrame& f) {
    frames.push_back(std::move(f));
    return true;
  });
  return frames;
}

void expect_image(const std::string& npy, const RangeImage& want) {
  const NpyArray a = read_npy(npy);
  ASSERT_EQ(a.shape, (std::vector<size_t>{size_t(want.rows), size_t(want.cols), 2}));
  for (size_t i = 0; i < want.size(); ++i) {
    ASSERT_EQ(a.data[2 * i], want.range[i]) << i;
    ASSERT_EQ(a.data[2 * i + 1], want.intensity[i]) << i;
  }
}

}  // namespace

TEST(CliCapture, OusterFrameToFileAndAllFramesToAFolder) {
  Scratch dir;
  const OusterSpec s(OusterProfile::LowData, 8);
  write_ouster_capture(dir, s);
  const auto frames = decoded(dir);
  ASSERT_EQ(frames.size(), 2u);

  CliRun r = tulip_cli("convert " + (dir / "cap.pcap") + " " + (dir / "f.npy") + " --meta " + (dir / "meta.json"));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("sensor frame 4"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("1 complete, 1 incomplete dropped"), std::string::npos) << r.out;
  expect_image(dir / "f.npy", frames[0].image);

  r = tulip_cli("convert " + (dir / "cap.pcap") + " " + (dir / "f.pcd") + " --meta " + (dir / "meta.json") +
                " --frame 1");
  ASSERT_EQ(r.code, 0) << r.out;
  const PointCloud pcd = read_scan(dir / "f.pcd");
  ASSERT_EQ(pcd.size(), frames[1].cloud.size());
  EXPECT_EQ(pcd.ring, frames[1].cloud.ring);
  EXPECT_EQ(pcd.points[10].x, frames[1].cloud.points[10].x);

  r = tulip_cli("convert " + (dir / "cap.pcap") + " " + (dir / "frames") + " --meta " + (dir / "meta.json"));
  ASSERT_EQ(r.code, 0) << r.out;
  expect_image(dir / "frames/000000.npy", frames[0].image);
  expect_image(dir / "frames/000001.npy", frames[1].image);
  EXPECT_FALSE(fs::exists(dir / "frames/000002.npy"));

  r = tulip_cli("convert " + (dir / "cap.pcap") + " " + (dir / "bins/") + " --meta " + (dir / "meta.json") +
                " --format bin --fields xyzirt");
  ASSERT_EQ(r.code, 0) << r.out;
  const PointCloud bin = read_scan(dir / "bins/000001.bin", ReadOptions{"xyzirt"});
  EXPECT_EQ(bin.size(), frames[1].cloud.size());
  EXPECT_EQ(bin.ring, frames[1].cloud.ring);
}

TEST(CliCapture, FailuresWriteNothing) {
  Scratch dir;
  const OusterSpec s(OusterProfile::LowData, 8);
  write_ouster_capture(dir, s);
  const std::string cap = dir / "cap.pcap";
  // Truncated capture: the folder is not created, no staging folder is left.
  write_bytes(dir / "cut.pcap", read_file(cap).substr(0, read_file(cap).size() - 300));
  CliRun r = tulip_cli("convert " + (dir / "cut.pcap") + " " + (dir / "out") + " --meta " + (dir / "meta.json"));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find(dir / "cut.pcap"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("truncated"), std::string::npos) << r.out;
  // Bad metadata names the metadata file and the field.
  write_bytes(dir / "bad.json", ouster_meta_json(s, MetaLayout::Flat).replace(1, 22, "\"beam_altitudes\""));
  r = tulip_cli("convert " + cap + " " + (dir / "x.npy") + " --meta " + (dir / "bad.json"));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find(dir / "bad.json"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("beam_altitude_angles"), std::string::npos) << r.out;
  // A frame beyond the capture.
  r = tulip_cli("convert " + cap + " " + (dir / "x.npy") + " --meta " + (dir / "meta.json") + " --frame 2");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("has 2 complete frames"), std::string::npos) << r.out;
  // Bad requests: both sensors, a model we do not know, --frame for a folder.
  EXPECT_EQ(tulip_cli("convert " + cap + " " + (dir / "x.npy") + " --meta " + (dir / "meta.json") + " --sensor vlp16").code, 2);
  EXPECT_EQ(tulip_cli("convert " + cap + " " + (dir / "x.npy") + " --sensor vlp99").code, 2);
  EXPECT_EQ(tulip_cli("convert " + cap + " " + (dir / "dir") + " --meta " + (dir / "meta.json") + " --frame 0").code, 2);
  EXPECT_EQ(tulip_cli("convert " + cap + " " + (dir / "x.npy")).code, 2);  // no sensor at all
  // Only the inputs remain.
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir.str())) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names, (std::vector<std::string>{"bad.json", "cap.pcap", "cut.pcap", "meta.json"}));
}

TEST(CliCapture, VelodyneToPoints) {
  Scratch dir;
  VeloSpec s;
  s.model = VelodyneModel::Vlp16, s.mode = 0x39, s.step = 40, s.start = 30000;
  s.packets = (6000 + 36000 + 9000) / s.step / 6;
  PcapBuilder b;
  for (int p = 0; p < s.packets; ++p) b.datagram(velodyne_packet(s, p), 2368, 1000);
  write_bytes(dir / "v.pcap", b.bytes);
  CaptureOptions o;
  o.velodyne_sensor = "vlp16", o.echo = VelodyneReturn::Last;
  std::vector<CaptureFrame> frames;
  read_capture(dir / "v.pcap", o, [&](CaptureFrame& f) {
    frames.push_back(std::move(f));
    return true;
  });
  ASSERT_EQ(frames.size(), 1u);
  const CliRun r = tulip_cli("convert " + (dir / "v.pcap") + " " + (dir / "v.pcd") + " --sensor vlp16 --return last");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find(std::to_string(frames[0].cloud.size()) + " points"), std::string::npos) << r.out;
  const PointCloud c = read_scan(dir / "v.pcd");
  ASSERT_EQ(c.size(), frames[0].cloud.size());
  EXPECT_EQ(c.points.back().z, frames[0].cloud.points.back().z);
  EXPECT_EQ(c.time, frames[0].cloud.time);
}

TEST(CliCapture, PrepareScansFromACaptureAndAFolder) {
  Scratch dir;
  const OusterSpec s(OusterProfile::LowData, 8);
  write_ouster_capture(dir, s);
  const auto frames = decoded(dir);
  ASSERT_EQ(frames.size(), 2u);
  // The capture's complete frames, projected with the sensor's own profile (the metadata).
  CliRun r = tulip_cli("prepare scans --input " + (dir / "cap.pcap") + " --meta " + (dir / "meta.json") + " --out " +
                       (dir / "ds") + " --val-every 2 --quiet");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("prepared 2 frames"), std::string::npos) << r.out;
  const SensorProfile p = resolve_profile(dir / "meta.json");
  expect_image(dir / "ds/train/00000000.npy", project(frames[0].cloud, p));
  expect_image(dir / "ds/val/00000000.npy", project(frames[1].cloud, p));
  // The same frames as files in a folder give the same dataset.
  r = tulip_cli("convert " + (dir / "cap.pcap") + " " + (dir / "pcds/") + " --meta " + (dir / "meta.json") +
                " --format pcd");
  ASSERT_EQ(r.code, 0) << r.out;
  r = tulip_cli("prepare scans --input " + (dir / "pcds") + " --profile " + (dir / "meta.json") + " --out " +
                (dir / "ds2") + " --val-every 2 --quiet");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(read_file(dir / "ds2/train/00000000.npy"), read_file(dir / "ds/train/00000000.npy"));
  EXPECT_EQ(read_file(dir / "ds2/val/00000000.npy"), read_file(dir / "ds/val/00000000.npy"));
  // A capture without its sensor, a folder without a profile, a truncated capture: errors, nothing written.
  EXPECT_EQ(tulip_cli("prepare scans --input " + (dir / "cap.pcap") + " --out " + (dir / "x")).code, 2);
  EXPECT_EQ(tulip_cli("prepare scans --input " + (dir / "pcds") + " --out " + (dir / "x")).code, 2);
  write_bytes(dir / "cut.pcap", read_file(dir / "cap.pcap").substr(0, read_file(dir / "cap.pcap").size() - 300));
  r = tulip_cli("prepare scans --input " + (dir / "cut.pcap") + " --meta " + (dir / "meta.json") + " --out " +
                (dir / "x") + " --quiet");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find(dir / "cut.pcap"), std::string::npos) << r.out;
  EXPECT_TRUE(!fs::exists(dir / "x") || fs::is_empty(dir / "x"));
}

TEST(CliCapture, UpsampleACaptureAsItsFramesInFiles) {
  // A VLP-16 capture of two complete turns, upsampled with the shipped KITTI
  // model: the same clouds as its frames converted to files and upsampled
  // as a folder.
  Scratch dir;
  VeloSpec s;
  s.model = VelodyneModel::Vlp16, s.mode = 0x37, s.step = 40, s.start = 30000;
  s.packets = (6000 + 2 * 36000 + 9000) / s.step / 12;
  PcapBuilder b;
  for (int p = 0; p < s.packets; ++p) b.datagram(velodyne_packet(s, p), 2368, 1000);
  write_bytes(dir / "v.pcap", b.bytes);
  CliRun r = tulip_cli("convert " + (dir / "v.pcap") + " " + (dir / "frames/") + " --sensor vlp16 --format pcd");
  ASSERT_EQ(r.code, 0) << r.out;
  ASSERT_TRUE(fs::exists(dir / "frames/000001.pcd")) << r.out;
  ASSERT_FALSE(fs::exists(dir / "frames/000002.pcd")) << r.out;
  r = tulip_cli("upsample --input " + (dir / "frames") + " --out " + (dir / "from_files") + " --quiet");
  ASSERT_EQ(r.code, 0) << r.out;
  r = tulip_cli("upsample --input " + (dir / "v.pcap") + " --sensor vlp16 --out " + (dir / "from_capture") + " --quiet");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("upsampled 2 of 2 complete frames"), std::string::npos) << r.out;
  for (const std::string f : {"/000000.ply", "/000001.ply"}) {
    ASSERT_TRUE(fs::exists(dir / "from_capture" + f)) << f;
    EXPECT_EQ(read_file(dir / "from_capture" + f), read_file(dir / "from_files" + f)) << f;
  }
  // A capture cut short: an error naming it, no output folder, no staging left.
  write_bytes(dir / "cut.pcap", b.bytes.substr(0, b.bytes.size() - 300));
  r = tulip_cli("upsample --input " + (dir / "cut.pcap") + " --sensor vlp16 --out " + (dir / "cut") + " --quiet");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find(dir / "cut.pcap"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir / "cut"));
  for (const auto& e : fs::directory_iterator(dir.str()))
    EXPECT_EQ(e.path().filename().string().find(".cut.partial"), std::string::npos) << e.path();
  // A capture without its sensor is a usage error.
  EXPECT_EQ(tulip_cli("upsample --input " + (dir / "v.pcap") + " --out " + (dir / "x")).code, 2);
}
