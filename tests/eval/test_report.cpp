#include <gtest/gtest.h>

#include <filesystem>
#include <regex>
#include <set>
#include <unistd.h>

#include "eval/report.h"
#include "lidar/scan_io.h"
#include "util/atomic_file.h"
#include "util/error.h"

using namespace tulip;
namespace fs = std::filesystem;

namespace {
std::vector<float> scene(const SensorProfile& p, float shift) {
  std::vector<float> img(size_t(p.rows) * p.cols);
  for (int r = 0; r < p.rows; ++r)
    for (int c = 0; c < p.cols; ++c)
      img[size_t(r) * p.cols + c] = c % 7 == 0 ? 0.f : (6.f + 0.5f * float(r) + shift + float(c % 40)) / p.max_range;
  return img;
}
}  // namespace

TEST(Report, WritesHtmlReferencingEveryFile) {
  const SensorProfile p = builtin_profile("kitti");
  const auto gt = scene(p, 0.f), pred = scene(p, 0.7f);
  ReportInput in;
  in.profile = p;
  const FrameMetrics m = evaluate_frame(gt.data(), pred.data(), p, 4);
  in.methods = {{"tulip", {m, m}}, {"bilinear", {evaluate_frame(gt.data(), gt.data(), p, 4)}}};
  in.frames = {{"000042", "tulip", gt, pred}, {"000042", "bilinear", gt, gt}};
  const fs::path dir = fs::temp_directory_path() / ("tulip_report_test_" + std::to_string(::getpid()));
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
  const fs::path dir = fs::temp_directory_path() / ("tulip_report_bad_" + std::to_string(::getpid()));
  EXPECT_THROW(write_report(dir.string(), in), UsageError);
  fs::remove_all(dir);
}
