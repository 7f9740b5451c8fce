// tulip::Upsampler: scans and range images in, dense clouds out; measured
// rows preserved exactly; the valid interval; errors.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <limits>
#include <set>

#include "eval/metrics.h"
#include "lidar/prediction.h"
#include "infer/kernels/gemm.h"
#include "infer/upsampler.h"
#include "lidar/projection.h"
#include "lidar/scan_io.h"
#include "model/checkpoint.h"
#include "model/lidarsr.h"
#include "tests/infer/infer_test_util.h"
#include "util/error.h"

using namespace tulip;
using tulip::testing::Scratch;
using tulip::testing::tiny_config;

namespace {

const std::string kScan = std::string(TULIP_FIXTURES) + "/projection/kitti_scan.bin";

Upsampler tiny_upsampler(int mc = 0, uint64_t seed = 21) {
  UpsamplerOptions o;
  o.mc_passes = mc;
  o.mc_batch = 3;
  return Upsampler(make_tulip(tiny_config(), seed), builtin_profile("kitti"), o);
}

// A full-resolution kitti image with returns everywhere in 3..40 m.
RangeImage full_image() {
  RangeImage im(64, 1024);
  for (int r = 0; r < 64; ++r)
    for (int c = 0; c < 1024; ++c) {
      im.at(r, c) = 3.f + 0.5f * r + 0.01f * c;
      im.intensity[size_t(r) * 1024 + c] = 0.25f;
    }
  return im;
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(Upsampler, ScanKeepsMeasuredRowsAndValidRange) {
  Upsampler up = tiny_upsampler();
  EXPECT_EQ(up.factor(), 4);
  EXPECT_EQ(up.low_profile().rows, 16);
  const PointCloud scan = read_scan(kScan);
  const RangeImage low = up.low_image(scan);
  const RangeImage expect_low = project(scan, builtin_profile("kitti").downsampled(4));
  ASSERT_EQ(low.range, expect_low.range);

  const UpsampleResult r = up.upsample(scan);
  ASSERT_EQ(r.image.rows, 64);
  ASSERT_EQ(r.image.cols, 1024);
  EXPECT_TRUE(r.sigma.empty());
  size_t returned = 0, predicted = 0;
  for (int row = 0; row < 64; ++row)
    for (int c = 0; c < 1024; ++c) {
      const float v = r.image.at(row, c);
      if (row % 4 == 0) {
        // The measured rows, bit for bit, with their intensity.
        ASSERT_EQ(v, low.at(row / 4, c)) << row << "," << c;
        ASSERT_EQ(r.image.intensity[size_t(row) * 1024 + c], low.intensity[size_t(row / 4) * 1024 + c]);
      } else if (v != 0.f) {
        ASSERT_GE(v, 2.f - 1e-4f);  // kitti keeps [2/80, 1] of the prediction
        ASSERT_LE(v, 80.f + 1e-4f);
        ++predicted;
      }
      returned += v > 0.f;
    }
  EXPECT_GT(predicted, 0u);
  // One point per returned pixel, at the high-res profile's unprojection.
  ASSERT_EQ(r.cloud.size(), returned);
  const PointCloud all = unproject(r.image, up.high_profile());
  size_t k = 0;
  for (int row = 0; row < 64; ++row)
    for (int c = 0; c < 1024; ++c)
      if (r.image.at(row, c) > 0.f) {
        const Point& p = all.points[point_index(up.high_profile(), row, c)];
        ASSERT_EQ(r.cloud.points[k].x, p.x);
        ASSERT_EQ(r.cloud.points[k].z, p.z);
        ++k;
      }
  // Every measured return of the low-res grid is in the cloud.
  size_t measured = 0;
  for (float v : low.range) measured += v > 0.f;
  EXPECT_GE(r.cloud.size(), measured);
}

namespace {

// A KITTI-like scan stored ring by ring (intensity = ring), `rings` beams
// from 2 deg down to -24 deg, non-uniform as the HDL-64E's.
PointCloud ring_major_scan(int rings, int keep_every) {
  PointCloud c;
  for (int k = 0; k < rings; k += keep_every) {
    const double el = (k < 32 ? 2.0 - k / 3.0 : -8.83 - (k - 32) * 0.5) * 3.14159265358979 / 180;
    for (int j = 0; j < 2048; ++j) {
      const double az = j * 2 * 3.14159265358979 / 2048, r = 8 + (j % 97) * 0.2;
      c.points.push_back({float(r * std::cos(el) * std::cos(az)), float(r * std::cos(el) * std::sin(az)),
                          float(r * std::sin(el)), float(k)});
    }
  }
  return c;
}

}  // namespace

TEST(Upsampler, SixteenRingScanGoesOnTheRowsNearestItsRingsElevations) {
  // Every 4th ring of an HDL-64E-like scan: its beams do not sit on rows 0, 4,
  // 8, ... of the reference's bins; each ring goes on the low-res row nearest
  // its elevation, where the truth's row of that elevation is.
  Upsampler up = tiny_upsampler();
  std::string how;
  const RangeImage low = up.low_image(ring_major_scan(64, 4), "sub.bin", &how);
  EXPECT_NE(how.find("ring order"), std::string::npos) << how;
  const SensorProfile& lp = up.low_profile();
  int filled_rows = 0;
  for (int r = 0; r < 16; ++r) {
    std::set<float> rings;
    for (int u = 0; u < 1024; ++u)
      if (low.at(r, u) > 0.f) rings.insert(low.intensity[size_t(r) * 1024 + u]);
    if (rings.empty()) continue;
    ASSERT_EQ(rings.size(), 1u) << "row " << r;
    const int k = int(*rings.begin());
    const double el = k < 32 ? 2.0 - k / 3.0 : -8.83 - (k - 32) * 0.5;
    for (int other = 0; other < 16; ++other)
      EXPECT_LE(std::fabs(lp.elevation_of_row(r) - el), std::fabs(lp.elevation_of_row(other) - el) + 1e-6)
          << "ring " << k << " on row " << r << ", nearer row " << other;
    ++filled_rows;
  }
  EXPECT_GE(filled_rows, 12);
  const RangeImage full = up.low_image(ring_major_scan(64, 1), "full.bin", &how);
  EXPECT_NE(how.find("full scan of 64 rings"), std::string::npos) << how;
  EXPECT_EQ(full.range, project(ring_major_scan(64, 1), up.low_profile()).range);
  const std::string msg = error_of([&] { up.low_image(ring_major_scan(64, 2), "half.bin"); });
  EXPECT_NE(msg.find("half.bin: the scan has 32 rings"), std::string::npos) << msg;
  EXPECT_THROW(up.low_image(ring_major_scan(64, 2), "half.bin"), DataError);
}

TEST(Upsampler, RangeImagesLowOrFullResolution) {
  Upsampler up = tiny_upsampler();
  const RangeImage full = full_image();
  const RangeImage low = up.low_image(full);
  ASSERT_EQ(low.rows, 16);
  for (int r = 0; r < 16; ++r) EXPECT_EQ(low.at(r, 7), full.at(4 * r, 7));
  EXPECT_EQ(up.low_image(low).range, low.range);  // low-res images pass unchanged
  const UpsampleResult a = up.upsample(full), b = up.upsample(low);
  EXPECT_EQ(a.image.range, b.image.range);
}

TEST(Upsampler, BatchesEqualSingleFrames) {
  Upsampler up = tiny_upsampler();
  std::vector<RangeImage> lows;
  for (int i = 0; i < 3; ++i) {
    RangeImage f = full_image();
    for (float& v : f.range) v += 2.f * float(i);
    lows.push_back(up.low_image(f));
  }
  const auto batched = up.upsample(lows, 2);
  ASSERT_EQ(batched.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    const auto single = up.upsample(std::vector<RangeImage>{lows[size_t(i)]}, 1)[0];
    ASSERT_EQ(single.image.range.size(), batched[size_t(i)].image.range.size());
    double worst = 0;
    for (size_t k = 0; k < single.image.range.size(); ++k)
      worst = std::max(worst, double(std::fabs(single.image.range[k] - batched[size_t(i)].image.range[k])));
    EXPECT_LT(worst, 1e-3) << "frame " << i;
  }
}

TEST(Upsampler, McGivesSigmaAndDropsUncertainPixels) {
  Upsampler up = tiny_upsampler(/*mc=*/6);
  const RangeImage low = up.low_image(full_image());
  const UpsampleResult r = up.upsample(low);
  ASSERT_EQ(r.sigma.size(), size_t(64) * 1024);
  float max_sigma = 0;
  for (float s : r.sigma) {
    ASSERT_TRUE(std::isfinite(s));
    max_sigma = std::max(max_sigma, s);
  }
  EXPECT_GT(max_sigma, 0.f);  // tiny_config has drop path 0.1
  EXPECT_FLOAT_EQ(up.threshold(), 0.03f);
  // A λ large enough keeps every predicted pixel: nothing uncertain.
  UpsamplerOptions o;
  o.mc_passes = 4;
  o.threshold = 1e6f;
  Upsampler lenient(make_tulip(tiny_config(), 21), builtin_profile("kitti"), o);
  EXPECT_EQ(lenient.upsample(low).uncertain, 0u);
}

TEST(Upsampler, McIsReproducibleFrameByFrame) {
  Upsampler up = tiny_upsampler(/*mc=*/4);
  const RangeImage low = up.low_image(full_image());
  RangeImage other = low;
  for (float& r : other.range) r *= 0.9f;
  // A frame alone, and after another frame in the same call: the same samples.
  const std::vector<UpsampleResult> pair = up.upsample(std::vector<RangeImage>{other, low});
  const UpsampleResult alone = up.upsample(low);
  EXPECT_EQ(alone.sigma, pair[1].sigma);
  EXPECT_EQ(alone.image.range, pair[1].image.range);
  // Another seed draws other samples.
  UpsamplerOptions o = up.options();
  o.seed = 1;
  Upsampler reseeded(make_tulip(tiny_config(), 21), builtin_profile("kitti"), o);
  EXPECT_NE(reseeded.upsample(low).sigma, alone.sigma);
}

// The caller's torch random stream goes on where it was, and a frame's MC
// samples do not depend on it.
TEST(Upsampler, McLeavesTheProgramsGeneratorAsItWas) {
  Upsampler up = tiny_upsampler(/*mc=*/3);
  const RangeImage low = up.low_image(full_image());
  torch::manual_seed(5);
  const torch::Tensor expected = torch::rand({8});
  torch::manual_seed(5);
  const UpsampleResult first = up.upsample(low);
  EXPECT_TRUE(torch::equal(torch::rand({8}), expected));
  torch::manual_seed(123);
  EXPECT_EQ(up.upsample(low).sigma, first.sigma);
}

// before_call runs before each network call; what it throws abandons the
// call, and the next call gives what a fresh Upsampler gives.
TEST(Upsampler, BeforeCallRunsBeforeEachNetworkCallAndMayAbandonIt) {
  struct Stop {};
  int calls = 0, stop_at = -1;
  UpsamplerOptions o;
  o.mc_passes = 7;
  o.mc_batch = 3;  // 3 calls a frame
  o.before_call = [&] {
    if (++calls == stop_at) throw Stop{};
  };
  Upsampler up(make_tulip(tiny_config(), 21), builtin_profile("kitti"), o);
  const RangeImage low = up.low_image(full_image());
  const UpsampleResult fresh = up.upsample(low);
  EXPECT_EQ(calls, 3);
  calls = 0, stop_at = 2;
  torch::manual_seed(5);
  const torch::Tensor expected = torch::rand({8});
  torch::manual_seed(5);
  EXPECT_THROW(up.upsample(low), Stop);
  EXPECT_EQ(calls, 2);
  EXPECT_TRUE(torch::equal(torch::rand({8}), expected));  // the program's generator as it was
  stop_at = -1;
  const UpsampleResult again = up.upsample(low);
  EXPECT_EQ(again.sigma, fresh.sigma);
  EXPECT_EQ(again.image.range, fresh.image.range);
  // Without MC: one call per batch of frames.
  o.mc_passes = 0;
  calls = 0;
  Upsampler plain(make_tulip(tiny_config(), 21), builtin_profile("kitti"), o);
  plain.upsample(std::vector<RangeImage>(5, low), /*batch=*/2);
  EXPECT_EQ(calls, 3);
}

TEST(Upsampler, BadInputsNameTheSource) {
  Upsampler up = tiny_upsampler();
  RangeImage wrong(32, 1024);
  std::string msg = error_of([&] { up.low_image(wrong, "x.npy"); });
  EXPECT_NE(msg.find("x.npy"), std::string::npos) << msg;
  EXPECT_NE(msg.find("32x1024"), std::string::npos) << msg;
  EXPECT_THROW(up.low_image(wrong, "x.npy"), DataError);

  RangeImage nan_image = full_image();
  nan_image.at(8, 5) = std::numeric_limits<float>::quiet_NaN();
  msg = error_of([&] { up.low_image(nan_image, "n.npy"); });
  EXPECT_NE(msg.find("n.npy: non-finite value at row 8, column 5"), std::string::npos) << msg;

  PointCloud cloud = read_scan(kScan);
  cloud.points[17].y = std::numeric_limits<float>::infinity();
  cloud.points[40].z = std::numeric_limits<float>::quiet_NaN();  // the first bad point is named
  msg = error_of([&] { up.low_image(cloud, "s.bin"); });
  EXPECT_NE(msg.find("s.bin: point 17"), std::string::npos) << msg;
  EXPECT_THROW(up.low_image(cloud, "s.bin"), DataError);
}

TEST(Upsampler, CheckpointSizesMustFitTheProfile) {
  Scratch dir;
  const std::string ck = dir / "tiny.pth";
  save_checkpoint(ck, *make_tulip(tiny_config(), 5));
  UpsamplerOptions o;
  o.checkpoint = ck;
  EXPECT_EQ(Upsampler(o).high_profile().rows, 64);  // kitti fits
  o.profile = "durlar";
  const std::string msg = error_of([&] { Upsampler u(o); });
  EXPECT_NE(msg.find(ck), std::string::npos) << msg;
  EXPECT_NE(msg.find("16x1024 to 64x1024"), std::string::npos) << msg;
  EXPECT_THROW(Upsampler u(o), DataError);
  // A custom sensor of another width.
  const std::string prof = dir / "narrow.json";
  std::ofstream(prof) << R"({"name": "narrow", "rows": 64, "cols": 512, "max_range": 80, "fov_up": 2, "fov_down": -24.8})";
  o.profile = prof;
  EXPECT_THROW(Upsampler u(o), DataError);
  o.profile = "kitti";
  o.checkpoint = dir / "missing.pth";
  EXPECT_THROW(Upsampler u(o), DataError);
}

TEST(Upsampler, LidarSrRunsItsFastPathInTheAskedOrDefaultPrecision) {
  LidarSrConfig c;  // kitti's 16x1024 -> 64x1024, narrow
  c.filters = 4;
  torch::manual_seed(3);
  LidarSrNet net(c);
  {
    torch::NoGradGuard ng;
    net->head->bias.fill_(0.5);  // outputs above the final ReLU's 0
  }
  net->eval();
  Image in(16, 1024);
  for (size_t i = 0; i < in.data.size(); ++i) in.data[i] = 0.05f + 0.3f * float(i % 97) / 97.f;
  const torch::Tensor want =
      net->forward(torch::from_blob(in.data.data(), {1, 1, 16, 1024}).clone()).reshape({-1});
  auto predicted = [&](Precision p) {
    UpsamplerOptions o;
    o.precision = p;
    Upsampler up(Network(net), builtin_profile("kitti"), o);
    const Image got = up.predict({in}, 1)[0].mean;
    return torch::from_blob(const_cast<float*>(got.data.data()), {int64_t(got.data.size())}).clone();
  };
  const double scale = want.abs().max().item<double>();
  ASSERT_GT(scale, 0.1);
  EXPECT_LT(tulip::testing::max_diff(predicted(Precision::fp32), want), 2e-5 * std::max(1.0, scale));
  if (!kernels::bf16_supported()) {
    EXPECT_THROW(predicted(Precision::bf16), UsageError);
    return;
  }
  const torch::Tensor bf16 = predicted(Precision::bf16);
  const double d = tulip::testing::max_diff(bf16, want);  // only the fast path has bf16
  EXPECT_GT(d, 0.0);
  EXPECT_LT(d, 0.05 * scale);
  // The default: bf16 where the CPU has it natively, as for TULIP.
  const torch::Tensor automatic = predicted(Precision::automatic);
  EXPECT_TRUE(torch::equal(automatic, kernels::bf16_native() ? bf16 : predicted(Precision::fp32)));
}
