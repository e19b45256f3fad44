// lights.json / lights.lp / spheres.json: what the calibration writes, read back by the
// photometric stereo's reader (lights/lights.h).
#include <gtest/gtest.h>

#include <cmath>

#include "capture/calibration/light_calibration.h"
#include "core/file_util.h"
#include "core/json.h"
#include "lights/lights.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {

LightCalibrationResult MakeResult() {
  LightCalibrationResult result;
  DetectedSphere mirror;
  mirror.kind = SphereKind::kMirror;
  mirror.center_px = {100, 80};
  mirror.radius_px = 30;
  result.spheres.spheres.push_back(mirror);
  result.spheres.usable_ = true;
  for (int i = 0; i < 3; ++i) {
    CalibratedLight light;
    light.index = i;
    light.channel = 10 + i;
    light.image = "frames/v0_l" + std::to_string(i) + ".dng";
    light.direction = Eigen::Vector3d(0.3 * (i - 1), -0.2, -1).normalized();
    light.intensity = 0.9 + 0.1 * i;
    light.color_rgb = Eigen::Vector3d(1.1, 1.0, 0.9);
    light.usable = true;
    if (i == 2) light.position_in_cam = Eigen::Vector3d(0.1, -0.2, 0.1);
    if (i == 2) light.radiant_intensity = 1.2;
    result.lights.push_back(light);
  }
  result.lights_calibrated = 3;
  result.usable_ = true;
  return result;
}

TEST(CalibrationLightsIo, JsonAndLpReadBackThroughThePhotometricReader) {
  const LightCalibrationResult result = MakeResult();
  const auto dir = testing::MakeTempDir("lights_io") / "calib";
  ASSERT_TRUE(WriteLightCalibration(dir, result).ok());
  auto json = ReadLightFile(dir / "lights.json");
  ASSERT_TRUE(json.ok()) << json.status().ToString();
  auto lp = ReadLightFile(dir / "lights.lp");
  ASSERT_TRUE(lp.ok()) << lp.status().ToString();
  ASSERT_EQ(json->size(), 3);
  ASSERT_EQ(lp->size(), 3);
  for (int i = 0; i < 3; ++i) {
    EXPECT_LT((json->lights[i].direction - result.lights[i].direction).norm(), 1e-9);
    EXPECT_LT((lp->lights[i].direction - result.lights[i].direction).norm(), 1e-5);
    EXPECT_EQ(lp->lights[i].image, result.lights[i].image);
    EXPECT_EQ(json->lights[i].image, result.lights[i].image);
  }
  // R, G, B = relative intensity * colour; the near light carries its radiant intensity and position.
  EXPECT_NEAR(json->lights[0].intensity_rgb[0], 0.9 * 1.1, 1e-9);
  EXPECT_NEAR(json->lights[0].intensity_rgb[2], 0.9 * 0.9, 1e-9);
  EXPECT_FALSE(json->lights[0].position);
  ASSERT_TRUE(json->lights[2].position);
  EXPECT_NEAR(json->lights[2].intensity_rgb[1], 1.2, 1e-9);
  // The .lp file is in x right, y up, z toward the viewer: our (x, y, z) is written (x, -y, -z).
  auto text = ReadTextFile(dir / "lights.lp");
  ASSERT_TRUE(text.ok());
  EXPECT_EQ(text->substr(0, 2), "3\n");
  EXPECT_NE(text->find("frames/v0_l1.dng 0.000000 0.196116 0.980581"), std::string::npos) << *text;
  auto spheres = ReadJsonFile(dir / "spheres.json");
  ASSERT_TRUE(spheres.ok());
  EXPECT_EQ((*spheres)["spheres"][0]["kind"], "mirror");
}

TEST(CalibrationLightsIo, AnUnusableCalibrationWritesNoLights) {
  LightCalibrationResult result = MakeResult();
  result.usable_ = false;
  result.message = "1 of 3 lights calibrated";
  const auto dir = testing::MakeTempDir("lights_io_bad") / "calib";
  const Status status = WriteLightCalibration(dir, result);
  EXPECT_FALSE(status.ok());
  EXPECT_NE(status.message().find("1 of 3"), std::string::npos);
  EXPECT_TRUE(std::filesystem::exists(dir / "spheres.json"));
  EXPECT_FALSE(std::filesystem::exists(dir / "lights.json"));
}

}  // namespace
}  // namespace m23
