// The paper's hand-held flash on the virtual rig, end to end: an operator holds a flash somewhere
// else (unknown) for each exposure, its sync cord on the controller's channel, fired by the
// camera's X-sync through our firmware in simavr. Calibration finds every flash from the spheres
// alone (two mirrors: direction and position), and process runs to the end; its photometric
// normals are compared with an LED-ring session of the same object and view.
#include <gtest/gtest.h>

#include <cmath>

#include "capture/capture_job.h"
#include "core/file_util.h"
#include "core/image_io.h"
#include "pipeline/process.h"
#include "tests/testing/testing.h"
#include "tests/testing/virtual_rig.h"

namespace m23 {
namespace {

namespace fs = std::filesystem;

// The same scene for both sessions: the bumpy object at 640 x 480, two mirror balls and a matte one.
const char kScene[] =
    "object = \"bumpy\"\nobject_level = 5\nwidth_px = 640\nheight_px = 480\nfocal_px = 1500\nsamples_per_pixel = "
    "2\n";
const char kSpheres[] =
    "[[virtual.spheres]]\nkind = \"mirror\"\ncenter_m = [-0.1, 0.06, 0.55]\nradius_m = 0.0125\n"
    "[[virtual.spheres]]\nkind = \"mirror\"\ncenter_m = [-0.1, -0.06, 0.55]\nradius_m = 0.0125\n"
    "[[virtual.spheres]]\nkind = \"matte\"\ncenter_m = [0.1, 0.06, 0.55]\nradius_m = 0.0125\nreflectance = 0.85\n";
const char kSphereSettings[] =
    "[spheres]\nmirror_count = 2\nmirror_radius_m = 0.0125\nmatte_radius_m = 0.0125\nmin_radius_px = 15\n"
    "max_radius_px = 60\n";

std::string LedRig() {
  return testing::SmallVirtualRig("[0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22]", 1, std::string(kScene) + kSpheres,
                                  kSphereSettings);
}

// The hand-held rig: the profile's [lights] for 12 flashes on channel 40, the same scene.
std::string HandheldRig() {
  std::string rig = LedRig();
  const size_t from = rig.find("[lights]"), to = rig.find("[lights.controller]");
  rig.replace(from, to - from, "[lights]\nmode = \"handheld\"\ncount = 12\ntrigger_channel = 40\n");
  const size_t capture = rig.find("[capture]\n");
  rig.insert(capture + 10, "handheld_interval_ms = 1\n");
  const size_t spheres = rig.find("[[virtual.spheres]]");
  rig.insert(spheres, "flash_channel = 40\nflash_inner_deg = 25\nflash_cone_deg = 55\n");
  return rig;
}

// Captures and processes (calibrate, ps) a session of `rig`; the run's metrics.
Json CaptureAndProcess(const fs::path& dir, const std::string& rig) {
  EXPECT_TRUE(WriteFileAtomic(dir / "rig.toml", rig).ok());
  CaptureJobOptions job;
  job.rig_file = dir / "rig.toml";
  job.session_dir = dir / "session";
  job.render_executable = M23_MERGE23D;
  job.install_signals = false;
  const CaptureSessionResult capture = RunCaptureJob(job);
  EXPECT_TRUE(capture.usable()) << capture.message;
  ProcessOptions process;
  process.session = dir / "session";
  process.steps = {"calibrate", "ps"};
  const ProcessResult result = RunProcess(process);
  EXPECT_TRUE(result.status.ok()) << result.status.message() << "\n" << result.Summary();
  return result.metrics;
}

TEST(Handheld, FlashesFoundFromTheSpheresAloneAndNormalsMatchTheLedRing) {
  const fs::path dir = testing::MakeTempDir("handheld");
  const Json held = CaptureAndProcess(dir / "handheld", HandheldRig());
  const Json led = CaptureAndProcess(dir / "led", LedRig());
  std::printf("[measured] hand-held: %s\n[measured] LED ring: %s\n", held.dump().c_str(), led.dump().c_str());
  ASSERT_TRUE(held.contains("calibrate") && led.contains("ps"));
  // Every flash's direction from the spheres alone, against where the operator held it.
  EXPECT_LT(held["calibrate"]["v00"]["direction_error_mean_deg"].get<double>(), 0.5);

  // The two sessions' photometric normals, pixel by pixel where both have one.
  auto a = ReadNormalMap(dir / "handheld/session/processed/default/ps/views/000/normals.exr",
                         dir / "handheld/session/processed/default/ps/views/000/mask.png");
  auto b = ReadNormalMap(dir / "led/session/processed/default/ps/views/000/normals.exr",
                         dir / "led/session/processed/default/ps/views/000/mask.png");
  ASSERT_TRUE(a.ok() && b.ok());
  double sum = 0;
  int n = 0;
  for (int y = 0; y < a->normals.rows; ++y) {
    for (int x = 0; x < a->normals.cols; ++x) {
      if (!a->mask.at<uint8_t>(y, x) || !b->mask.at<uint8_t>(y, x)) continue;
      const cv::Vec3f p = a->normals.at<cv::Vec3f>(y, x), q = b->normals.at<cv::Vec3f>(y, x);
      sum += std::acos(std::clamp(static_cast<double>(p.dot(q)), -1.0, 1.0)) * 180 / M_PI;
      ++n;
    }
  }
  ASSERT_GT(n, 10000);
  const double mean = sum / n;
  const double held_truth = held["ps"]["v00"]["normal_error_mean_deg"].get<double>();
  const double led_truth = led["ps"]["v00"]["normal_error_mean_deg"].get<double>();
  std::printf(
      "[measured] hand-held against LED-ring normals: mean %.2f deg over %d pixels; against the truth "
      "%.2f and %.2f deg\n",
      mean, n, held_truth, led_truth);
  // The hand-held session is no worse than the LED ring's by more than a degree, against the truth.
  EXPECT_LT(held_truth - led_truth, 1.0);
  EXPECT_LT(mean, std::max(held_truth, led_truth) + 1.0);
}

}  // namespace
}  // namespace m23
