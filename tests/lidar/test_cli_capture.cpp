// `tulip convert CAPTURE.pcap ...` through the binary: one frame, a folder of
// frames, and failures that leave nothing behind.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <set>
#include <thread>

#include "lidar/formats/capture.h"
#include "lidar/npy.h"
#include "lidar/profile.h"
#include "lidar/projection.h"
#include "lidar/scan_io.h"
#include "tests/support/cli.h"
#include "tests/lidar/capture_test_util.h"
#include "tests/lidar/lidar_test_util.h"
#include "util/progress.h"  // strprintf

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
  o.sensor = "vlp16", o.echo = Echo::Last;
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

TEST(CliCapture, HesaiToRangeImagesAndPointsAndUpsampled) {
  Scratch dir;
  HesaiSpec s;
  s.mode = 0x39, s.start = 33000;
  s.packets = (3000 + 36000 + 3000) / s.step / 3;
  PcapBuilder b;
  for (int p = 0; p < s.packets; ++p) b.datagram(hesai_packet(s, p), 2368, 1000);
  write_bytes(dir / "h.pcap", b.bytes);
  CaptureOptions o;
  o.sensor = "pandar64", o.echo = Echo::Last;
  std::vector<CaptureFrame> frames;
  read_capture(dir / "h.pcap", o, [&](CaptureFrame& f) {
    frames.push_back(std::move(f));
    return true;
  });
  ASSERT_EQ(frames.size(), 1u);
  CliRun r = tulip_cli("convert " + (dir / "h.pcap") + " " + (dir / "h.pcd") + " --sensor pandar64 --return last");
  ASSERT_EQ(r.code, 0) << r.out;
  const PointCloud c = read_scan(dir / "h.pcd");
  ASSERT_EQ(c.size(), frames[0].cloud.size());
  EXPECT_EQ(c.ring, frames[0].cloud.ring);
  EXPECT_EQ(c.time, frames[0].cloud.time);
  r = tulip_cli("convert " + (dir / "h.pcap") + " " + (dir / "frames/") + " --sensor pandar64 --return last");
  ASSERT_EQ(r.code, 0) << r.out;
  const RangeImage img = read_range_image(dir / "frames/000000.npy");
  EXPECT_EQ(img.rows, 64);
  EXPECT_EQ(img.cols, 1800);
  EXPECT_EQ(img.range, frames[0].image.range);
  // Its 64 rings are a full Pandar64 scan: the pandar64 profile places them by the ring field.
  r = tulip_cli("convert " + (dir / "h.pcd") + " " + (dir / "p.npy") + " --profile pandar64");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(read_range_image(dir / "p.npy").rows, 64);
  // As a dataset (the pandar64 profile), and upsampled by the shipped KITTI model (every 4th ring kept).
  r = tulip_cli("prepare scans --input " + (dir / "h.pcap") + " --sensor pandar64 --return last --profile pandar64 "
                "--out " + (dir / "ds"));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("prepared 1 frames"), std::string::npos) << r.out;
  r = tulip_cli("upsample --input " + (dir / "h.pcap") + " --sensor pandar64 --return last --out " + (dir / "up") +
                " --quiet");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("a full scan of 64 rings"), std::string::npos) << r.out;
  EXPECT_GT(read_scan(dir / "up/000000.ply").size(), 10000u);
  // A missing angle-correction file is named; nothing is written.
  r = tulip_cli("convert " + (dir / "h.pcap") + " " + (dir / "none/") + " --sensor pandar64 --calibration " +
                (dir / "angles.csv"));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find(dir / "angles.csv"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir / "none"));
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

namespace {

// Opens the FIFO `path` for writing once a reader has it open (false after
// `seconds`, so a reader that never comes cannot hang the test).
int open_fifo_writer(const std::string& path, double seconds) {
  for (int k = 0; k < int(seconds * 100); ++k) {
    const int fd = ::open(path.c_str(), O_WRONLY | O_NONBLOCK);
    if (fd >= 0) {
      ::fcntl(fd, F_SETFL, ::fcntl(fd, F_GETFL) & ~O_NONBLOCK);
      return fd;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return -1;
}

bool write_fd(int fd, const std::string& bytes) {
  for (size_t done = 0; done < bytes.size();) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n <= 0) return false;
    done += size_t(n);
  }
  return true;
}

// Files of the hidden folders a run stages `target` in (beside it).
size_t staged_files(const fs::path& target) {
  size_t n = 0;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(target.parent_path(), ec))
    if (e.path().filename().string().rfind("." + target.filename().string() + ".partial-", 0) == 0)
      for (auto it = fs::recursive_directory_iterator(e.path(), ec); !ec && it != fs::recursive_directory_iterator();
           it.increment(ec))
        n += it->is_regular_file();
  return n;
}

// A VLP-16 capture of 14 turns, and where its first six frames are complete
// (the packet that starts the seventh).
struct LongCapture {
  std::string bytes;
  size_t first_part = 0;
};
LongCapture long_capture() {
  VeloSpec s;
  s.model = VelodyneModel::Vlp16, s.mode = 0x37, s.step = 40, s.start = 0;
  const int turn = 36000 / s.step / 12;  // packets
  s.packets = 14 * turn;
  PcapBuilder b;
  LongCapture c;
  for (int p = 0; p < s.packets; ++p) {
    b.datagram(velodyne_packet(s, p), 2368, 1000);
    if (p == 6 * turn) c.first_part = b.bytes.size();
  }
  c.bytes = b.bytes;
  return c;
}

// `args` reading the FIFO dir/v.pcap, fed the capture's first part; the
// pid once the run has staged `files` files of `frames`, the FIFO's fd in `fd`.
pid_t start_on_fifo(const Scratch& dir, const std::vector<std::string>& args, const LongCapture& cap,
                    const fs::path& frames, size_t files, int& fd) {
  ::signal(SIGPIPE, SIG_IGN);  // a reader gone early fails the writes, not the test
  EXPECT_EQ(::mkfifo((dir / "v.pcap").c_str(), 0600), 0);
  const pid_t pid = spawn_tulip(args, dir / "log.txt");
  fd = open_fifo_writer(dir / "v.pcap", 60);
  EXPECT_GE(fd, 0) << read_file(dir / "log.txt");
  EXPECT_TRUE(write_fd(fd, cap.bytes.substr(0, cap.first_part)));
  for (int k = 0; k < 6000 && staged_files(frames) < files; ++k) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_GE(staged_files(frames), files) << read_file(dir / "log.txt");
  return pid;
}

}  // namespace

// SIGINT while a capture is read (from a FIFO, so the stop comes in the
// middle for certain): convert, upsample and prepare exit 130 saying nothing
// was written, and leave neither their output nor its staging.
TEST(CliCapture, StoppedBySigintWritesNothing) {
  const LongCapture cap = long_capture();
  for (const std::string cmd : {"convert", "upsample", "prepare"}) {
    Scratch dir;
    const fs::path out = dir.path() / "out";
    const std::string fifo = dir / "v.pcap";
    std::vector<std::string> args = {cmd, "--input", fifo, "--sensor", "vlp16", "--out", out.string(), "--quiet"};
    fs::path staged = out;  // what is staged beside itself
    std::string says = "stopped: nothing written to " + out.string();
    if (cmd == "convert") args = {"convert", fifo, out.string() + "/", "--sensor", "vlp16"};
    if (cmd == "upsample") args.insert(args.end(), {"--batch", "2"});
    if (cmd == "prepare") {
      args.insert(args.begin() + 1, "scans");
      staged = out / "train", says = "stopped: " + out.string() + " is as it was";
    }
    int fd = -1;
    const pid_t pid = start_on_fifo(dir, args, cap, staged, 1, fd);
    ::kill(pid, SIGINT);
    write_fd(fd, cap.bytes.substr(cap.first_part));  // the rest, for a run still reading (one that stopped does not)
    ::close(fd);
    EXPECT_EQ(wait_exit(pid), 130) << cmd;
    const std::string log = read_file(dir / "log.txt");
    EXPECT_NE(log.find(says), std::string::npos) << cmd << ": " << log;
    std::set<std::string> left = names_in(dir.path());  // no frames, no staging
    EXPECT_EQ(left.erase("log.txt") + left.erase("v.pcap"), 2u);
    if (left.erase("out")) {
      EXPECT_EQ(names_in(out), std::set<std::string>{}) << cmd;  // prepare's, made empty
    }
    EXPECT_EQ(left, std::set<std::string>{}) << cmd;
  }
}

// A second SIGINT quits at once (the run here waits for input that does
// not come); the staging it leaves is removed by the next run of that
// output on this host.
TEST(CliCapture, SecondSigintQuitsAtOnceAndTheNextRunTidiesUp) {
  const LongCapture cap = long_capture();
  Scratch dir;
  const fs::path frames = dir.path() / "frames";
  int fd = -1;
  // All six frames of the first part staged: the run then waits for more.
  const pid_t pid = start_on_fifo(dir, {"convert", dir / "v.pcap", frames.string() + "/", "--sensor", "vlp16"}, cap,
                                  frames, 6, fd);
  ::kill(pid, SIGINT);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  int status = 0;
  EXPECT_EQ(::waitpid(pid, &status, WNOHANG), 0);  // still waiting for the next frame
  ::kill(pid, SIGINT);
  bool ended = false;
  for (int k = 0; k < 1000 && !ended; ++k) {
    ended = ::waitpid(pid, &status, WNOHANG) == pid;
    if (!ended) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  if (!ended) {  // still waiting after 10 s: the second SIGINT did nothing
    ::kill(pid, SIGKILL);
    ::waitpid(pid, &status, 0);
  }
  ASSERT_TRUE(ended) << read_file(dir / "log.txt");
  EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGINT) << status;
  ::close(fd);
  EXPECT_NE(read_file(dir / "log.txt").find("stopping after the work in hand"), std::string::npos)
      << read_file(dir / "log.txt");
  EXPECT_GT(staged_files(frames), 0u);
  fs::remove(dir / "v.pcap");
  write_bytes(dir / "v.pcap", cap.bytes);
  const CliRun r = tulip_cli("convert " + (dir / "v.pcap") + " " + frames.string() + "/ --sensor vlp16");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(staged_files(frames), 0u);
  EXPECT_EQ(names_in(dir.path()), (std::set<std::string>{"frames", "log.txt", "v.pcap"}));
  EXPECT_EQ(names_in(frames).size(), 14u) << r.out;  // a frame a turn
}

// SIGINT while a folder of scans is prepared over an old dataset: exit 130,
// the old splits byte for byte, no hidden folder.
TEST(CliCapture, PrepareAFolderStoppedBySigintKeepsTheOldSplits) {
  Scratch dir;
  write_bytes(dir / "v.pcap", long_capture().bytes);
  ASSERT_EQ(tulip_cli("convert " + (dir / "v.pcap") + " " + (dir / "pcds/") + " --sensor vlp16 --format pcd").code, 0);
  const fs::path ds = dir.path() / "ds";
  CliRun r = tulip_cli("prepare scans --input " + (dir / "pcds") + " --profile vlp16 --out " + ds.string() +
                       " --val-every 2 --quiet");
  ASSERT_EQ(r.code, 0) << r.out;
  const std::set<std::string> train = names_in(ds / "train"), val = names_in(ds / "val");
  const std::string first = read_file((ds / "train/00000000.npy").string());
  fs::create_directories(dir.path() / "many");  // 5000 names for the 14 scans: seconds of work
  for (int i = 0; i < 5000; ++i)
    fs::create_hard_link(dir.path() / "pcds" / strprintf("%06d.pcd", i % 14), dir.path() / "many" / strprintf("%05d.pcd", i));
  const pid_t pid = spawn_tulip({"prepare", "scans", "--input", dir / "many", "--profile", "vlp16", "--out",
                                 ds.string(), "--force", "--quiet"},
                                dir / "log.txt");
  for (int k = 0; k < 6000 && staged_files(ds / "train") == 0; ++k) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  ::kill(pid, SIGINT);
  EXPECT_EQ(wait_exit(pid), 130) << read_file(dir / "log.txt");
  EXPECT_NE(read_file(dir / "log.txt").find("stopped: " + ds.string() + " is as it was"), std::string::npos)
      << read_file(dir / "log.txt");
  EXPECT_EQ(names_in(ds), (std::set<std::string>{"train", "val"}));
  EXPECT_EQ(names_in(ds / "train"), train);
  EXPECT_EQ(names_in(ds / "val"), val);
  EXPECT_EQ(read_file((ds / "train/00000000.npy").string()), first);
}
