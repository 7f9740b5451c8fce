// upsample_stream (infer/upsample_stream.h): the overlapped stages give what
// upsample() gives, frame by frame and in order; a bad frame is counted and
// skipped; an unexpected error stops the stream and comes back out; a stream
// of unknown length ends at its last frame; a capture's frames come in order.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <stdexcept>
#include <vector>

#include "infer/upsample_stream.h"
#include "infer/upsampler.h"
#include "tests/infer/infer_test_util.h"
#include "tests/lidar/capture_test_util.h"
#include "util/atomic_file.h"
#include "tests/support/scratch.h"
#include "util/error.h"

using namespace tulip;
using tulip::testing::tiny_config;

namespace {

Upsampler stream_upsampler() { return Upsampler(make_tulip(tiny_config(), 5), builtin_profile("kitti"), {}); }

// Low-res kitti images that differ from frame to frame.
RangeImage frame_image(size_t i) {
  RangeImage im(16, 1024);
  for (int r = 0; r < 16; ++r)
    for (int c = 0; c < 1024; ++c) im.at(r, c) = 4.f + float(i) + 0.7f * r + 0.005f * c;
  return im;
}

// A Velodyne capture from 200 degrees through two whole turns and a half:
// two complete frames.
void write_two_turns(VelodyneModel model, const std::filesystem::path& path) {
  tulip::testing::VeloSpec v;
  v.model = model, v.step = 17;
  v.packets = (16000 + 2 * 36000 + 18000) / v.step / tulip::testing::velo_firings_per_packet(v);
  tulip::testing::PcapBuilder b;
  for (int p = 0; p < v.packets; ++p)
    b.datagram(tulip::testing::velodyne_packet(v, p), 2368, 1600000000000000000ull + uint64_t(p) * 1000000);
  std::ofstream(path, std::ios::binary) << b.bytes;
}

}  // namespace

TEST(UpsampleStream, EqualsUpsampleFrameByFrameInOrder) {
  Upsampler up = stream_upsampler();
  const size_t n = 7;
  std::vector<size_t> order;
  std::vector<UpsampleResult> got(n);
  StreamOptions o;
  o.batch = 3;
  o.depth = 1;
  size_t progress_calls = 0;
  const StreamStats s = upsample_stream(
      up, n, [](size_t i) { return frame_image(i); },
      [&](size_t i, const UpsampleResult& r) {
        order.push_back(i);
        got[i] = r;
      },
      [](size_t i, const std::string& why) { ADD_FAILURE() << "frame " << i << ": " << why; },
      [&](const StreamStats&) { ++progress_calls; }, o);
  EXPECT_EQ(s.frames, n);
  EXPECT_EQ(s.failed, 0u);
  EXPECT_EQ(progress_calls, 3u);  // batches of 3, 3, 1
  EXPECT_GT(s.network_s, 0.0);
  EXPECT_GE(s.wall_s, s.network_s);
  EXPECT_EQ(order, (std::vector<size_t>{0, 1, 2, 3, 4, 5, 6}));
  for (size_t i = 0; i < n; ++i) {
    const UpsampleResult want = up.upsample(std::vector<RangeImage>{frame_image(i)}, 1)[0];
    EXPECT_EQ(got[i].image.range, want.image.range) << i;
    EXPECT_EQ(got[i].cloud.size(), want.cloud.size()) << i;
  }
}

TEST(UpsampleStream, BadFramesAreCountedAndTheRestGoOn) {
  Upsampler up = stream_upsampler();
  std::vector<size_t> written, failed;
  StreamOptions o;
  o.batch = 2;
  const StreamStats s = upsample_stream(
      up, 6,
      [](size_t i) {
        if (i == 1) throw DataError("frame one is unreadable");
        return frame_image(i);
      },
      [&](size_t i, const UpsampleResult&) {
        if (i == 4) throw DataError("disk full for frame four");
        written.push_back(i);
      },
      [&](size_t i, const std::string& why) {
        failed.push_back(i);
        EXPECT_TRUE(why.find(i == 1 ? "unreadable" : "disk full") != std::string::npos) << why;
      },
      {}, o);
  EXPECT_EQ(s.frames, 4u);
  EXPECT_EQ(s.failed, 2u);
  EXPECT_EQ(written, (std::vector<size_t>{0, 2, 3, 5}));
  EXPECT_EQ(failed.size(), 2u);
}

TEST(UpsampleStream, UnexpectedErrorsStopTheStreamAndAreRethrown) {
  Upsampler up = stream_upsampler();
  StreamOptions o;
  o.batch = 1;
  o.depth = 1;
  size_t written = 0;
  // From the writer: the network must not block on a full queue.
  EXPECT_THROW(upsample_stream(
                   up, 20, [](size_t i) { return frame_image(i); },
                   [&](size_t i, const UpsampleResult&) {
                     if (i == 2) throw std::runtime_error("writer broke");
                     ++written;
                   },
                   {}, {}, o),
               std::runtime_error);
  EXPECT_EQ(written, 2u);
  // From the reader.
  EXPECT_THROW(upsample_stream(
                   up, 20,
                   [](size_t i) {
                     if (i == 3) throw std::logic_error("reader broke");
                     return frame_image(i);
                   },
                   [](size_t, const UpsampleResult&) {}, {}, {}, o),
               std::logic_error);
  EXPECT_THROW(upsample_stream(up, 1, frame_image, [](size_t, const UpsampleResult&) {}, {}, {}, StreamOptions{0, 1}),
               UsageError);
}

TEST(UpsampleStream, AStreamOfUnknownLengthEndsAtItsLastFrame) {
  // A capture's frames: next(i) until it has none; a frame that next or its
  // job cannot make is skipped.
  Upsampler up = stream_upsampler();
  std::vector<size_t> asked, written, failed;
  StreamOptions o;
  o.batch = 2;
  const StreamStats s = upsample_stream(
      up,
      [&](size_t i) -> std::optional<FrameJob> {
        asked.push_back(i);
        if (i == 6) return std::nullopt;
        if (i == 2) throw DataError("frame two cannot be placed");
        return FrameJob([i] {
          if (i == 3) throw DataError("frame three is damaged");
          return frame_image(i);
        });
      },
      [&](size_t i, const UpsampleResult& r) {
        written.push_back(i);
        EXPECT_EQ(r.image.range, up.upsample(std::vector<RangeImage>{frame_image(i)}, 1)[0].image.range) << i;
      },
      [&](size_t i, const std::string&) { failed.push_back(i); }, {}, o);
  EXPECT_EQ(s.frames, 4u);
  EXPECT_EQ(s.failed, 2u);
  EXPECT_EQ(asked, (std::vector<size_t>{0, 1, 2, 3, 4, 5, 6}));  // in order, not asked again after the end
  EXPECT_EQ(written, (std::vector<size_t>{0, 1, 4, 5}));
  EXPECT_EQ(failed, (std::vector<size_t>{2, 3}));
}

TEST(UpsampleStream, ACaptureGivesEachCompleteFrameAsItsCloudAlone) {
  // An HDL-64E capture: two complete frames.
  tulip::testing::Scratch dir;
  write_two_turns(VelodyneModel::Hdl64e, dir / "v.pcap");
  CaptureOptions opt;
  opt.sensor = "hdl64";
  std::vector<PointCloud> clouds;
  read_capture(dir / "v.pcap", opt, [&](CaptureFrame& f) { return clouds.push_back(f.cloud), true; });
  ASSERT_EQ(clouds.size(), 2u);

  Upsampler up = stream_upsampler();
  std::vector<size_t> written;
  std::map<std::string, size_t> rows_from;
  StreamOptions o;
  o.batch = 2;
  const StreamStats s = upsample_capture(
      up, dir / "v.pcap", opt,
      [&](size_t i, const UpsampleResult& r) {
        written.push_back(i);
        const UpsampleResult want = up.upsample(std::vector<RangeImage>{up.low_image(clouds[i])}, 1)[0];
        EXPECT_EQ(r.image.range, want.image.range) << i;
      },
      [](size_t i, const std::string& why) { ADD_FAILURE() << "frame " << i << ": " << why; }, {}, o, &rows_from);
  EXPECT_EQ(s.frames, 2u);
  EXPECT_EQ(written, (std::vector<size_t>{0, 1}));
  ASSERT_EQ(rows_from.size(), 1u);
  EXPECT_EQ(rows_from.begin()->second, 2u);

  // Frames that cannot be placed (32 rings fit neither of kitti's grids):
  // each is counted and named, nothing written.
  write_two_turns(VelodyneModel::Hdl32e, dir / "v32.pcap");
  CaptureOptions opt32;
  opt32.sensor = "hdl32";
  std::vector<size_t> failed;
  const StreamStats s32 = upsample_capture(
      up, dir / "v32.pcap", opt32, [](size_t, const UpsampleResult&) { ADD_FAILURE(); },
      [&](size_t i, const std::string& why) {
        failed.push_back(i);
        EXPECT_NE(why.find("v32.pcap frame " + std::to_string(i)), std::string::npos) << why;
      });
  EXPECT_EQ(s32.frames, 0u);
  EXPECT_EQ(s32.failed, 2u);
  EXPECT_EQ(failed, (std::vector<size_t>{0, 1}));

  // A capture cut short: the frames before the damage (as read_capture gives
  // them before its error) written, then the reader's error naming the file.
  const std::string whole = read_file(dir / "v.pcap");
  std::ofstream(dir / "cut.pcap", std::ios::binary) << whole.substr(0, whole.size() - 300);
  std::vector<size_t> before;
  EXPECT_THROW(read_capture(dir / "cut.pcap", opt, [&](CaptureFrame&) { return before.push_back(before.size()), true; }),
               DataError);
  ASSERT_FALSE(before.empty());
  written.clear();
  try {
    upsample_capture(
        up, dir / "cut.pcap", opt, [&](size_t i, const UpsampleResult&) { written.push_back(i); }, {}, {}, o);
    ADD_FAILURE() << "no error";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("cut.pcap"), std::string::npos) << e.what();
  }
  EXPECT_EQ(written, before);

  // A capture that cannot be read at all: its error, naming it.
  std::ofstream(dir / "bad.pcap", std::ios::binary) << "not a capture at all";
  try {
    upsample_capture(up, dir / "bad.pcap", opt, [](size_t, const UpsampleResult&) { ADD_FAILURE(); }, {});
    ADD_FAILURE() << "no error";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.pcap"), std::string::npos) << e.what();
  }
}
