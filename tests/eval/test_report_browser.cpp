// The report in a real browser: headless Chromium opens it from file://,
// every 3D viewer draws its points with no script error, and a screenshot
// is taken (Debian: chromium, installed by `make deps`).
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <regex>

#include "eval/report.h"
#include "tests/eval/report_test_util.h"
#include "util/atomic_file.h"
#include "tests/support/scratch.h"

using namespace tulip;
namespace fs = std::filesystem;

namespace {

// stdout of a shell command, or "" when it fails.
std::string run(const std::string& cmd, int* code) {
  std::string out;
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return out;
  char buf[4096];
  for (size_t n; (n = std::fread(buf, 1, sizeof buf, p)) > 0;) out.append(buf, n);
  *code = ::pclose(p);
  return out;
}

const char* const kChromium =
    "chromium --headless=new --no-sandbox --disable-gpu --use-angle=swiftshader --enable-unsafe-swiftshader "
    "--virtual-time-budget=15000 --hide-scrollbars";


}  // namespace

TEST(ReportBrowser, EveryViewerDrawsItsPointsInChromium) {
  int code = -1;
  run("command -v chromium", &code);
  ASSERT_EQ(code, 0) << "chromium is not installed (`make deps` installs it)";
  const SensorProfile p = builtin_profile("kitti");
  const auto gt = tulip::testing::scene(p, 0.f, 5), pred = tulip::testing::scene(p, 0.5f, 5);
  ReportInput in;
  in.profile = p;
  in.methods = {{"tulip", {evaluate_frame(gt.data(), pred.data(), p, 4)}},
                {"bilinear", {evaluate_frame(gt.data(), gt.data(), p, 4)}}};
  in.frames = {{"000007", "tulip", gt, pred}, {"000007", "bilinear", gt, gt}};
  const fs::path dir = tulip::testing::fresh_path("report_browser");
  fs::remove_all(dir);
  const std::string html = write_report(dir.string(), in);

  const std::string dom = run(std::string(kChromium) + " --dump-dom file://" + html + " 2>/dev/null", &code);
  ASSERT_EQ(code, 0) << dom;
  const std::regex canvas("<canvas id=\"(v_[^\"]+)\" class=\"cloud\"([^>]*)>");
  int viewers = 0;
  for (auto it = std::sregex_iterator(dom.begin(), dom.end(), canvas); it != std::sregex_iterator(); ++it) {
    ++viewers;
    const std::string id = (*it)[1], attrs = (*it)[2];
    std::smatch drawn, lit;
    ASSERT_TRUE(std::regex_search(attrs, drawn, std::regex("data-drawn=\"([0-9]+)\""))) << id << attrs;
    ASSERT_TRUE(std::regex_search(attrs, lit, std::regex("data-lit=\"([0-9]+)\""))) << id << attrs;
    EXPECT_GT(std::stoi(drawn[1]), 10000) << id;  // truth and prediction points handed to WebGL
    EXPECT_GT(std::stoi(lit[1]), 1000) << id;     // and pixels they lit on the canvas
  }
  EXPECT_EQ(viewers, 2);
  EXPECT_EQ(dom.find("data-errors"), std::string::npos) << "script errors in the report";

  const fs::path shot = dir / "screenshot.png";
  run(std::string(kChromium) + " --window-size=1280,2600 --screenshot=" + shot.string() + " file://" + html +
          " >/dev/null 2>&1",
      &code);
  ASSERT_EQ(code, 0);
  ASSERT_TRUE(fs::exists(shot));
  EXPECT_GT(fs::file_size(shot), 20000u);
  const std::string png = read_file(shot.string());
  EXPECT_EQ(png.substr(1, 3), "PNG");
  // Kept for a person to look at.
  const fs::path kept = fs::temp_directory_path() / "tulip_report_browser_screenshot.png";
  fs::copy_file(shot, kept, fs::copy_options::overwrite_existing);
  std::printf("screenshot: %s\n", kept.c_str());
  fs::remove_all(dir);
}
