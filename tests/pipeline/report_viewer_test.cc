// The report's 3D comparison (pipeline/internal/report.h, pipeline/web/viewer.js) on meshes with
// a known error: a bumpy sphere is the truth, the smooth sphere the coarse mesh, the bumps at four
// fifths of their height the enhanced one (a fifth of the coarse mesh's error). Without a browser: the viewer's files
// next to the report, the error scale (the coarse mesh's 95th percentile) and the fallback without three.js. In
// headless Chromium (label browser), opened from disk: the canvas is drawn on both sides of the split, the coarse side
// is redder than the enhanced side (its error is five times larger), the error colours turn off with their checkbox,
// and the console has no error. M23_BROWSER_SHOTS=DIR keeps the screenshot there.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <opencv2/imgcodecs.hpp>
#include <regex>

#include "core/file_util.h"
#include "core/mesh_io.h"
#include "core/shapes.h"
#include "pipeline/internal/report.h"
#include "tests/testing/testing.h"
#include "tests/testing/webdriver.h"

namespace m23 {
namespace {

namespace fs = std::filesystem;

constexpr double kBump = 0.05;  // bump height, of the unit radius

// The unit sphere with radial bumps of height `amplitude` (same vertices and faces for every amplitude).
Mesh Bumpy(double amplitude) {
  Mesh mesh = MakeSphere(5);
  for (Eigen::Vector3d& v : mesh.vertices) {
    const Eigen::Vector3d n = v.normalized();
    v = n * (1 + amplitude * std::sin(9 * n.x()) * std::sin(9 * n.y()) * std::sin(9 * n.z()));
  }
  return mesh;
}

class ReportViewerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    base_ = testing::MakeTempDir("report-viewer");
    in_.run_dir = base_ / "run";
    in_.truth_dir = base_ / "truth";
    in_.session = base_;
    in_.session_id = "viewer-test";
    in_.rig_name = "none";
    for (const fs::path& dir : {in_.truth_dir, in_.run_dir / "align", in_.run_dir / "merge"})
      ASSERT_TRUE(EnsureDirectory(dir).ok());
    ASSERT_TRUE(WriteMeshPly(in_.truth_dir / "object.ply", Bumpy(kBump)).ok());
    ASSERT_TRUE(WriteMeshPly(in_.run_dir / "align" / "coarse.ply", Bumpy(0)).ok());
    ASSERT_TRUE(WriteMeshPly(in_.run_dir / "merge" / "enhanced.ply", Bumpy(0.8 * kBump)).ok());
    out_ = in_.run_dir / "report";
  }
  ReportInputs in_;
  fs::path base_, out_;
};

TEST_F(ReportViewerTest, TheViewerIsWrittenBesideTheReport) {
  if (!fs::exists(in_.three_js_dir / "three.min.js"))
    GTEST_SKIP() << in_.three_js_dir << " has no three.js: scripts/install-deps installs libjs-three";
  ASSERT_TRUE(WriteReport(in_, out_).ok());
  for (const char* file : {"report.html", "meshes.js", "viewer.js", "js/three.min.js", "js/OrbitControls.js"})
    EXPECT_TRUE(fs::is_regular_file(out_ / file)) << file;
  auto html = ReadTextFile(out_ / "report.html");
  ASSERT_TRUE(html.ok());
  EXPECT_NE(html->find("<h2>3D comparison</h2>"), std::string::npos);
  // The scale: the 95th percentile of the coarse mesh's distance to the truth, the bumps' height
  // at most (the product of three sines reaches 1 only at a few points).
  std::smatch match;
  ASSERT_TRUE(std::regex_search(*html, match, std::regex(R"(<span>([0-9.e-]+) \(([0-9.]+)% of the radius)")))
      << html->substr(0, 2000);
  const double scale = std::stod(match[1]);
  EXPECT_GT(scale, 0.3 * kBump);
  EXPECT_LE(scale, kBump * 1.01);
  auto meshes = ReadTextFile(out_ / "meshes.js");
  ASSERT_TRUE(meshes.ok());
  EXPECT_EQ(meshes->rfind("window.M23_MESHES = ", 0), 0u);
  const Json data = Json::parse(meshes->substr(20, meshes->size() - 22));
  ASSERT_EQ(data["meshes"].size(), 2u);
  EXPECT_EQ(data["meshes"][0]["faces"], MakeSphere(5).faces.size());
  EXPECT_TRUE(data["meshes"][1].contains("errors"));
  EXPECT_NEAR(data["scale"].get<double>(), scale, 1e-3 * scale);
}

TEST_F(ReportViewerTest, WithoutThreeJsTheReportSaysWhatIsMissing) {
  in_.three_js_dir = base_ / "no-three";
  ASSERT_TRUE(WriteReport(in_, out_).ok());
  auto html = ReadTextFile(out_ / "report.html");
  ASSERT_TRUE(html.ok());
  EXPECT_NE(html->find("The 3D viewer needs three.js (Debian's libjs-three"), std::string::npos);
  EXPECT_FALSE(fs::exists(out_ / "meshes.js"));
  // The rest of the report is still there: the heatmaps on the same scale.
  EXPECT_TRUE(fs::is_regular_file(out_ / "img" / "coarse_error.png"));
}

// Mean of (red - blue) over the object's pixels (those not the background) in `region`, and
// their count.
std::pair<double, int> Redness(const cv::Mat& image, const cv::Rect& region) {
  double sum = 0;
  int count = 0;
  for (int y = region.y; y < region.y + region.height; ++y) {
    for (int x = region.x; x < region.x + region.width; ++x) {
      const cv::Vec3b p = image.at<cv::Vec3b>(y, x);                                             // B, G, R
      if (std::abs(p[0] - 0x16) + std::abs(p[1] - 0x16) + std::abs(p[2] - 0x16) < 24) continue;  // background
      sum += p[2] - p[0];
      ++count;
    }
  }
  return {count ? sum / count : 0.0, count};
}

TEST_F(ReportViewerTest, DrawnInARealBrowser) {
  if (const std::string missing = testing::BrowserMissing(); !missing.empty()) GTEST_SKIP() << missing;
  if (!fs::exists(in_.three_js_dir / "three.min.js"))
    GTEST_SKIP() << in_.three_js_dir << " has no three.js: scripts/install-deps installs libjs-three";
  ASSERT_TRUE(WriteReport(in_, out_).ok());
  auto started = testing::Browser::Start(1200, 1000);
  ASSERT_TRUE(started.ok()) << started.status().ToString();
  testing::Browser& browser = **started;
  ASSERT_TRUE(browser.Navigate("file://" + (out_ / "report.html").string()).ok());
  const Status ready = browser.WaitUntil("return !!window.M23_VIEWER && window.M23_VIEWER.ready;", 30);
  ASSERT_TRUE(ready.ok()) << ready.ToString() << "; status line: "
                          << browser.Execute("return document.querySelector('.viewer-status').textContent;")->dump();
  const StatusOr<Json> box = browser.Execute(
      "const c = document.querySelector('#viewer canvas'); c.scrollIntoView(); const r = c.getBoundingClientRect(); "
      "return [r.left, r.top, r.width, r.height, window.devicePixelRatio];");
  ASSERT_TRUE(box.ok());
  const double dpr = (*box)[4].get<double>();
  const cv::Rect canvas(
      static_cast<int>((*box)[0].get<double>() * dpr), static_cast<int>((*box)[1].get<double>() * dpr),
      static_cast<int>((*box)[2].get<double>() * dpr), static_cast<int>((*box)[3].get<double>() * dpr));
  auto shot = [&]() {
    StatusOr<std::string> png = browser.Screenshot();
    EXPECT_TRUE(png.ok()) << png.status().ToString();
    const std::vector<uchar> bytes(png->begin(), png->end());
    return cv::imdecode(bytes, cv::IMREAD_COLOR);
  };
  cv::Mat image = shot();
  ASSERT_FALSE(image.empty());
  if (const char* dir = std::getenv("M23_BROWSER_SHOTS")) cv::imwrite((fs::path(dir) / "report_viewer.png").string(), image);
  ASSERT_GE(image.cols, canvas.x + canvas.width);
  ASSERT_GE(image.rows, canvas.y + canvas.height);
  const cv::Rect left(canvas.x, canvas.y, canvas.width / 2 - 4, canvas.height);
  const cv::Rect right(canvas.x + canvas.width / 2 + 4, canvas.y, canvas.width / 2 - 4, canvas.height);
  const auto [coarse_red, coarse_pixels] = Redness(image, left);
  const auto [enhanced_red, enhanced_pixels] = Redness(image, right);
  std::printf("coarse side: %d object pixels, red - blue %.1f; enhanced side: %d, %.1f\n", coarse_pixels, coarse_red,
              enhanced_pixels, enhanced_red);
  // Drawn: the sphere fills a good part of each half.
  EXPECT_GT(coarse_pixels, left.area() / 10);
  EXPECT_GT(enhanced_pixels, right.area() / 10);
  // The coarse mesh's error is five times the enhanced one's: its side is redder.
  EXPECT_GT(coarse_red, enhanced_red + 20);

  // Error colours off: both sides grey (red and blue within a few levels).
  ASSERT_TRUE(
      browser.Execute("const h = document.querySelector('#viewer input.heat'); h.click(); return h.checked;").ok());
  ASSERT_TRUE(browser.WaitUntil("return window.M23_VIEWER.frames >= 2;", 10).ok());
  image = shot();
  const auto [grey_left, grey_left_pixels] = Redness(image, left);
  const auto [grey_right, grey_right_pixels] = Redness(image, right);
  EXPECT_LT(std::abs(grey_left), 8) << grey_left_pixels;
  EXPECT_LT(std::abs(grey_right), 8) << grey_right_pixels;

  // The split slider moves the divide: all of the canvas shows the enhanced mesh at 0.
  ASSERT_TRUE(browser
                  .Execute("const s = document.querySelector('#viewer input.split'); s.value = 0; "
                           "s.dispatchEvent(new Event('input')); return true;")
                  .ok());
  ASSERT_TRUE(browser.WaitUntil("return window.M23_VIEWER.split === 0;", 10).ok());

  StatusOr<std::vector<Json>> console = browser.ConsoleLog();
  ASSERT_TRUE(console.ok()) << console.status().ToString();
  for (const Json& line : *console) {
    std::printf("console %s: %s\n", line["level"].get<std::string>().c_str(),
                line["message"].get<std::string>().c_str());
    EXPECT_NE(line["level"], "SEVERE") << line.dump();
  }
}

}  // namespace
}  // namespace m23
