#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <regex>
#include <set>
#include <unistd.h>

#include "eval/report.h"
#include "tests/eval/report_test_util.h"
#include "lidar/scan_io.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "tests/support/scratch.h"

using namespace tulip;
namespace fs = std::filesystem;

using tulip::testing::scene;

TEST(Report, WritesHtmlReferencingEveryFile) {
  const SensorProfile p = builtin_profile("kitti");
  const auto gt = scene(p, 0.f), pred = scene(p, 0.7f);
  ReportInput in;
  in.profile = p;
  const FrameMetrics m = evaluate_frame(gt.data(), pred.data(), p, 4);
  in.methods = {{"tulip", {m, m}}, {"bilinear", {evaluate_frame(gt.data(), gt.data(), p, 4)}}};
  in.frames = {{"000042", "tulip", gt, pred}, {"000042", "bilinear", gt, gt}};
  const fs::path dir = tulip::testing::fresh_path("report_test");
  fs::remove_all(dir);
  const std::string html_path = write_report(dir.string(), in);
  EXPECT_EQ(fs::path(html_path), dir / "index.html");
  const std::string html = read_file(html_path);

  std::set<std::string> referenced;
  const std::regex ref("(?:src|href)='([^']+)'");
  for (auto it = std::sregex_iterator(html.begin(), html.end(), ref); it != std::sregex_iterator(); ++it)
    referenced.insert((*it)[1]);
  for (const char* method : {"tulip", "bilinear"})
    for (const char* kind : {"_gt.png", "_pred.png", "_error.png", "_topdown.png", "_gt.ply", "_pred.ply"}) {
      const std::string name = std::string("000042_") + method + kind;
      EXPECT_TRUE(referenced.count(name)) << name;
      EXPECT_TRUE(fs::is_regular_file(dir / name)) << name;
      EXPECT_GT(fs::file_size(dir / name), 0u) << name;
    }
  for (const auto& r : referenced) EXPECT_TRUE(fs::exists(dir / r)) << r;  // no dangling reference
  EXPECT_NE(html.find("<svg"), std::string::npos);       // range-bin plot
  EXPECT_NE(html.find("bilinear"), std::string::npos);  // summary rows
  EXPECT_NE(html.find("30m+"), std::string::npos);
  // Returned points only: the PLY holds the non-zero pixels.
  const PointCloud back = read_scan((dir / "000042_tulip_gt.ply").string());
  size_t returned = 0;
  for (float v : gt) returned += v > 0.f;
  EXPECT_EQ(back.size(), returned);
  for (const auto& e : fs::directory_iterator(dir))  // atomic writes leave no temporaries
    EXPECT_EQ(e.path().filename().string().find(".tmp-"), std::string::npos) << e.path();
  fs::remove_all(dir);
}

TEST(Report, RejectsFrameOfWrongSize) {
  ReportInput in;
  in.profile = builtin_profile("kitti");
  in.frames = {{"f", "m", std::vector<float>(10, 0.1f), std::vector<float>(10, 0.1f)}};
  const fs::path dir = tulip::testing::fresh_path("report_bad");
  EXPECT_THROW(write_report(dir.string(), in), UsageError);
  fs::remove_all(dir);
}

namespace {
// The quoted base64 value of `key: '...'` in a viewer data script, decoded.
std::vector<uint8_t> field_bytes(const std::string& js, const std::string& key) {
  const size_t at = js.find(key + ": '");
  if (at == std::string::npos) return {};
  const size_t from = at + key.size() + 3, to = js.find('\'', from);
  const std::string b64 = js.substr(from, to - from);
  std::vector<uint8_t> out;
  uint32_t acc = 0;
  int bits = 0;
  for (char ch : b64) {
    const char* abc = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    const char* pos = std::strchr(abc, ch);
    if (ch == '=' || !pos) break;
    acc = acc << 6 | uint32_t(pos - abc);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out.push_back(uint8_t(acc >> bits & 0xff));
    }
  }
  return out;
}
}  // namespace

// The 3D viewer's data: every returned point of truth and prediction at 1 cm,
// and each predicted point's error; the scripts it needs are written beside.
TEST(Report, ViewerDataHoldsEveryReturnedPointAndItsError) {
  const SensorProfile p = builtin_profile("kitti");
  const auto gt = scene(p, 0.f), pred = scene(p, 0.7f);
  ReportInput in;
  in.profile = p;
  in.methods = {{"tulip", {evaluate_frame(gt.data(), pred.data(), p, 4)}}};
  in.frames = {{"000042", "tulip", gt, pred}};
  const fs::path dir = tulip::testing::fresh_path("report_viewer");
  fs::remove_all(dir);
  const std::string html = read_file(write_report(dir.string(), in));
  EXPECT_NE(html.find("<canvas id='v_000042_tulip'"), std::string::npos);
  for (const char* script : {"three.min.js", "report_viewer.js", "000042_tulip_cloud.js"}) {
    EXPECT_NE(html.find(std::string("src='") + script + "'"), std::string::npos) << script;
    EXPECT_GT(fs::file_size(dir / script), 1000u) << script;
  }
  const std::string js = read_file((dir / "000042_tulip_cloud.js").string());
  const PointCloud truth = read_scan((dir / "000042_tulip_gt.ply").string());
  const std::vector<uint8_t> g = field_bytes(js, "gt"), e = field_bytes(js, "err");
  ASSERT_EQ(g.size(), truth.size() * 3 * sizeof(int16_t));
  const int16_t* q = reinterpret_cast<const int16_t*>(g.data());
  for (size_t i = 0; i < truth.size(); i += 101) {
    EXPECT_NEAR(q[3 * i] * 0.01, truth.points[i].x, 0.0051) << i;
    EXPECT_NEAR(q[3 * i + 2] * 0.01, truth.points[i].z, 0.0051) << i;
  }
  const PointCloud predicted = read_scan((dir / "000042_tulip_pred.ply").string());
  ASSERT_EQ(e.size(), predicted.size());
  size_t off_by_07 = 0;  // the prediction is 0.7 m off wherever it is predicted: 0.7 / 5 * 255 = 36
  for (uint8_t v : e) off_by_07 += v == 36;
  EXPECT_GT(off_by_07, predicted.size() / 2);
  fs::remove_all(dir);
}
