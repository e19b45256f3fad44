// The real chrome-sphere photographs of the UW set (../shared/data/psm-uw/chrome): 12 frames,
// near-orthographic, no intrinsics, so the calibration runs in orthographic mode. lights.txt
// (x right, y up, z toward the camera, converted on reading) is a reference only: the data's
// README says its directions came from a crude centroid and agree to 1-9 degrees.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <opencv2/imgproc.hpp>

#include "capture/calibration/light_calibration.h"
#include "core/logging.h"
#include "image/decode.h"
#include "lights/lights.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {
namespace fs = std::filesystem;

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b)) * 180 / M_PI;
}

TEST(CalibrationUwChrome, DirectionsAgreeWithTheListedLights) {
  M23_REQUIRE_SHARED_DATA(dir, "psm-uw/chrome");
  M23_REQUIRE_SHARED_DATA(lights_txt, "psm-uw/lights.txt");
  DecodeOptions decode;
  decode.gamma_8bit = 1.0;  // as the photometric UW tests (the files measure as linear)
  std::vector<CalibrationFrame> frames;
  for (int i = 0; i < 12; ++i) frames.push_back({i, "chrome." + std::to_string(i) + ".tga"});
  const FrameLoader load = [&](int i) -> StatusOr<cv::Mat> {
    M23_ASSIGN_OR_RETURN(DecodedImage decoded, DecodeImage(dir / frames[i].image, decode));
    return decoded.image;
  };
  if (std::getenv("M23_CALIB_DEBUG")) (void)SetLogLevel("debug");
  LightCalibrationOptions options;
  options.orthographic = true;
  options.spheres.mirror_count = 1;
  options.spheres.matte_count = 0;
  auto result = CalibrateLights(frames, load, cv::Mat(), nullptr, options);
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  ASSERT_TRUE(result->usable()) << result->message;
  ASSERT_EQ(result->spheres.spheres.size(), 1u);
  const DetectedSphere& sphere = result->spheres.spheres[0];

  // The sphere against the circle of the data's mask (centroid, radius from the area).
  auto mask = DecodeImage(dir / "chrome.mask.tga", decode);
  ASSERT_TRUE(mask.ok()) << mask.status().ToString();
  cv::Mat grey, binary;
  mask->image.convertTo(grey, CV_32F);
  if (grey.channels() == 3) cv::cvtColor(grey, grey, cv::COLOR_BGR2GRAY);
  binary = grey > 32768;
  const cv::Moments m = cv::moments(binary, true);
  const Eigen::Vector2d mask_center(m.m10 / m.m00, m.m01 / m.m00);
  const double mask_radius = std::sqrt(m.m00 / M_PI);
  std::printf(
      "measured uw chrome sphere: centre (%.2f, %.2f) radius %.2f px, residual %.3f px, %d of %d edge points; "
      "mask circle (%.2f, %.2f) radius %.2f\n",
      sphere.center_px.x(), sphere.center_px.y(), sphere.radius_px, sphere.residual_px, sphere.edge_inliers,
      sphere.edge_points, mask_center.x(), mask_center.y(), mask_radius);
  EXPECT_EQ(sphere.kind, SphereKind::kMirror);
  EXPECT_LT((sphere.center_px - mask_center).norm(), 2.0);
  EXPECT_NEAR(sphere.radius_px, mask_radius, 2.0);

  auto reference = ReadLightFile(lights_txt);
  ASSERT_TRUE(reference.ok()) << reference.status().ToString();
  ASSERT_EQ(reference->size(), 12);
  double sum = 0, worst = 0;
  for (int i = 0; i < 12; ++i) {
    const CalibratedLight& light = result->lights[i];
    const double angle = AngleDeg(light.direction, reference->lights[i].direction);
    std::printf("measured uw chrome light %2d: highlight (%.2f, %.2f)%s, %.2f degrees from lights.txt\n", i,
                light.mirrors[0].highlight.pixel.x(), light.mirrors[0].highlight.pixel.y(),
                light.mirrors[0].highlight.saturated ? " saturated" : "", angle);
    sum += angle;
    worst = std::max(worst, angle);
  }
  std::printf("measured uw chrome: mean %.2f, max %.2f degrees from lights.txt\n", sum / 12, worst);
  EXPECT_LT(sum / 12, 5.0);
  EXPECT_LT(worst, 10.0);

  // The outputs read back through the photometric reader, both formats, same directions.
  const fs::path calib = testing::MakeTempDir("uw_chrome_calib") / "calib";
  ASSERT_TRUE(WriteLightCalibration(calib, *result).ok());
  for (const char* name : {"lights.json", "lights.lp"}) {
    auto back = ReadLightFile(calib / name);
    ASSERT_TRUE(back.ok()) << back.status().ToString();
    ASSERT_EQ(back->size(), 12) << name;
    for (int i = 0; i < 12; ++i) {
      EXPECT_LT(AngleDeg(back->lights[i].direction, result->lights[i].direction), 1e-3) << name << " " << i;
    }
  }
}

}  // namespace
}  // namespace m23
