// Sphere detection and light calibration on frames rendered by the virtual rig
// (capture/virtual/scene.h), against the scene's truth.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <opencv2/imgcodecs.hpp>

#include "capture/calibration/light_calibration.h"
#include "capture/virtual/scene.h"
#include "core/logging.h"
#include "lights/lights.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {
using virtual_rig::VirtualScene;
using virtual_rig::VirtualSceneOptions;

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b)) * 180 / M_PI;
}

// One view's frames: the dark (ambient) frame and one per LED, exposed so that the matte sphere
// stays well below clipping (the mirror's highlights clip).
struct Rendered {
  std::unique_ptr<VirtualScene> scene;
  cv::Mat ambient;
  std::vector<cv::Mat> frames;
  std::vector<CalibrationFrame> names;
};

// Rendering takes about 8 s a frame at the default size; M23_CALIB_RENDER_CACHE names a folder
// where the frames are kept (16-bit PNG) between runs, under `name`.
cv::Mat RenderOne(const VirtualScene& scene, uint64_t mask, double exposure_s, uint64_t shot, const std::string& name) {
  const char* cache = std::getenv("M23_CALIB_RENDER_CACHE");
  const std::filesystem::path path =
      cache ? std::filesystem::path(cache) / (name + "_" + std::to_string(shot) + ".png") : std::filesystem::path();
  if (cache && std::filesystem::exists(path)) return cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  cv::Mat frame = scene.Expose(scene.RenderRadiance(0, mask), exposure_s, shot);
  if (cache) {
    std::filesystem::create_directories(cache);
    cv::imwrite(path.string(), frame);
  }
  return frame;
}

Rendered Render(const VirtualSceneOptions& options, double exposure_s, const std::string& name) {
  if (std::getenv("M23_CALIB_DEBUG")) (void)SetLogLevel("debug");
  Rendered r;
  auto scene = VirtualScene::Create(options);
  M23_CHECK(scene.ok()) << scene.status().ToString();
  r.scene = std::move(scene).value();
  const auto start = std::chrono::steady_clock::now();
  r.ambient = RenderOne(*r.scene, 0, exposure_s, 0, name);
  for (const auto& led : r.scene->leds()) {
    r.frames.push_back(RenderOne(*r.scene, 1ull << led.channel, exposure_s, 1 + led.channel, name));
    r.names.push_back({led.channel, "v0_l" + std::to_string(led.channel) + ".dng"});
  }
  std::printf("rendered %zu frames in %.1f s\n", r.frames.size(),
              std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  return r;
}

LightCalibrationOptions Options(const VirtualScene& scene) {
  LightCalibrationOptions options;
  options.spheres.mirror_count = 0;
  options.spheres.matte_count = 0;
  for (const auto& s : scene.spheres()) {
    (s.kind == "mirror" ? options.spheres.mirror_count : options.spheres.matte_count) += 1;
    (s.kind == "mirror" ? options.spheres.mirror_radius_m : options.spheres.matte_radius_m) = s.radius_m;
  }
  options.highlight.saturation_level = scene.options().white_level;
  // The rig config's radius range: the object on the turntable is a big matte ball too.
  options.spheres.max_radius_px = 80;
  return options;
}

// The detected sphere of scene sphere `index` (nearest in the image).
const DetectedSphere* Match(const LightCalibrationResult& result, const VirtualScene& scene, int index) {
  const DetectedSphere* best = nullptr;
  for (const auto& s : result.spheres.spheres) {
    if (!best || (s.center_px - scene.SphereInImage(index).center_px).norm() <
                     (best->center_px - scene.SphereInImage(index).center_px).norm()) {
      best = &s;
    }
  }
  return best;
}

// The default rig: 24 LEDs on two rings, a mirror and a matte sphere 436 px left and right of
// the image centre, 262 px below it. Issue 5's targets: mean direction error <= 0.5 degrees, intensities within 2%.
TEST(CalibrationVirtualRig, DefaultRigDirectionsAndIntensities) {
  VirtualSceneOptions scene_options;
  scene_options.object = "sphere";
  scene_options.samples_per_pixel = 2;  // 2 s a frame instead of 8; the highlights are closed-form anyway
  const Rendered r = Render(scene_options, 0.02, "default");
  const VirtualScene& scene = *r.scene;
  const FrameLoader load = [&](int i) -> StatusOr<cv::Mat> { return r.frames[i]; };
  LightCalibrationOptions options = Options(scene);
  auto result = CalibrateLights(r.names, load, r.ambient, &scene.intrinsics(), options);
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  ASSERT_TRUE(result->usable()) << result->message;
  int mirror_index = -1, matte_index = -1;
  for (size_t i = 0; i < scene.spheres().size(); ++i) {
    (scene.spheres()[i].kind == "mirror" ? mirror_index : matte_index) = static_cast<int>(i);
  }
  for (int index : {mirror_index, matte_index}) {
    const DetectedSphere* s = Match(*result, scene, index);
    ASSERT_NE(s, nullptr);
    const auto truth = scene.SphereInImage(index);
    EXPECT_EQ(SphereKindName(s->kind), scene.spheres()[index].kind);
    std::printf(
        "measured virtual %s sphere: centre error %.3f px, radius error %.3f px (outline circle centre off "
        "by %.3f px), residual %.3f px, %d/%d edge points; 3D centre error %.2f mm\n",
        SphereKindName(s->kind), (s->center_px - truth.center_px).norm(), s->radius_px - truth.radius_px,
        (s->outline_center_px - truth.center_px).norm(), s->residual_px, s->edge_inliers, s->edge_points,
        s->center_in_cam ? 1000 * (*s->center_in_cam - scene.spheres()[index].center_in_cam).norm() : -1.0);
    EXPECT_LT((s->center_px - truth.center_px).norm(), 0.1);
    EXPECT_NEAR(s->radius_px, truth.radius_px, 0.2);
  }
  const Eigen::Vector3d mirror_center = scene.spheres()[mirror_index].center_in_cam;
  const Eigen::Vector3d matte_center = scene.spheres()[matte_index].center_in_cam;
  double sum = 0, worst = 0, sum_matte = 0, worst_i = 0, sum_i = 0;
  double truth_mean = 0;
  for (const auto& led : scene.leds()) truth_mean += scene.Irradiance(led.channel, matte_center);
  truth_mean /= scene.leds().size();
  for (const auto& light : result->lights) {
    // Without a distance, the mirror measures the direction at its reflection point (a centimetre
    // from the centre: up to 1.4 degrees of parallax for these near LEDs); compare it there.
    ASSERT_TRUE(light.mirrors[0].surface_point_in_cam.has_value());
    const double angle =
        AngleDeg(light.direction, scene.LightDirection(light.channel, *light.mirrors[0].surface_point_in_cam));
    sum += angle;
    worst = std::max(worst, angle);
    const double matte_angle = light.matte_direction
                                   ? AngleDeg(*light.matte_direction, scene.LightDirection(light.channel, matte_center))
                                   : 99;
    sum_matte += matte_angle;
    const double truth_i = scene.Irradiance(light.channel, matte_center) / truth_mean;
    const double error_i = std::abs(light.intensity / truth_i - 1);
    sum_i += error_i;
    worst_i = std::max(worst_i, error_i);
    std::printf(
        "measured virtual light %2d: mirror %.3f deg, matte direction %.3f deg, intensity %.4f vs %.4f "
        "(%.2f%%)%s\n",
        light.channel, angle, matte_angle, light.intensity, truth_i, 100 * error_i,
        light.mirrors[0].highlight.saturated ? ", highlight saturated" : "");
  }
  const double n = result->lights.size();
  std::printf(
      "measured virtual default rig: mirror direction (at the reflection point) mean %.3f max %.3f deg; matte "
      "direction mean %.3f deg; "
      "intensity mean %.2f%% max %.2f%%\n",
      sum / n, worst, sum_matte / n, 100 * sum_i / n, 100 * worst_i);
  EXPECT_EQ(result->lights.size(), 24u);

  // With the rig's nominal LED distance (the mean over the LEDs, as a rig config gives it), the
  // parallax of the highlight's offset from the sphere's centre is removed.
  double nominal = 0;
  for (const auto& led : scene.leds()) nominal += (led.position_in_cam - mirror_center).norm();
  options.nominal_light_distance_m = nominal / scene.leds().size();
  auto corrected = CalibrateLightsWithSpheres(r.names, load, r.ambient, &scene.intrinsics(), result->spheres, options);
  ASSERT_TRUE(corrected.ok()) << corrected.status().ToString();
  double sum_c = 0, worst_c = 0;
  for (const auto& light : corrected->lights) {
    const double angle = AngleDeg(light.direction, scene.LightDirection(light.channel, mirror_center));
    sum_c += angle;
    worst_c = std::max(worst_c, angle);
  }
  std::printf("measured virtual default rig, nominal distance %.3f m: mirror direction mean %.3f max %.3f deg\n",
              options.nominal_light_distance_m, sum_c / n, worst_c);
  EXPECT_LT(sum_c / n, 0.5);
  EXPECT_LT(worst_c, 0.7);
  EXPECT_LT(sum / n, 0.5);
  EXPECT_LT(worst, 1.0);
  EXPECT_LT(sum_i / n, 0.01);
  EXPECT_LT(worst_i, 0.02);

  // The files read back with the same directions.
  const auto calib = testing::MakeTempDir("virtual_calib") / "calib";
  ASSERT_TRUE(WriteLightCalibration(calib, *result).ok());
  auto back = ReadLightFile(calib / "lights.json");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  ASSERT_EQ(back->size(), 24);
  EXPECT_LT(AngleDeg(back->lights[5].direction, result->lights[5].direction), 1e-6);
}

// Two mirror spheres and a matte one near the image centre: detection at sub-pixel accuracy, and
// each light's 3D position from the two reflected rays. (Detection used to miss the matte sphere
// here, and take the object ball for it: the Hough images and the tie-break in spheres.cc.)
VirtualSceneOptions CentralSpheres() {
  VirtualSceneOptions scene_options;
  scene_options.object = "sphere";
  scene_options.object_radius_m = 0.01;
  scene_options.object_distance_m = 0.7;
  scene_options.spheres = VirtualSceneOptions::DefaultSpheres();
  scene_options.spheres[0].center_in_cam = Eigen::Vector3d(-0.035, -0.02, 0.6);
  scene_options.spheres[1].center_in_cam = Eigen::Vector3d(0.035, -0.02, 0.6);
  virtual_rig::SphereTarget second = scene_options.spheres[0];
  second.center_in_cam = Eigen::Vector3d(0.0, 0.035, 0.6);
  scene_options.spheres.push_back(second);
  return scene_options;
}

// Each light's position error against the scene's LED, relative to its distance from the mirrors.
struct PositionErrors {
  int positions = 0;
  double mean_m = 0, worst_m = 0, mean_relative = 0, worst_relative = 0;
};
PositionErrors LightPositionErrors(const LightCalibrationResult& result, const VirtualScene& scene) {
  PositionErrors e;
  const Eigen::Vector3d between = (scene.spheres()[0].center_in_cam + scene.spheres()[2].center_in_cam) / 2;
  for (const auto& light : result.lights) {
    if (!light.position_in_cam) continue;
    ++e.positions;
    const Eigen::Vector3d truth = scene.Led(light.channel)->position_in_cam;
    const double error = (*light.position_in_cam - truth).norm();
    const double relative = error / (truth - between).norm();
    e.mean_m += error;
    e.worst_m = std::max(e.worst_m, error);
    e.mean_relative += relative;
    e.worst_relative = std::max(e.worst_relative, relative);
  }
  e.mean_m /= std::max(1, e.positions);
  e.mean_relative /= std::max(1, e.positions);
  return e;
}

// Issue 19: positions within 2 % of each LED's distance once the highlights are not clipped.
TEST(CalibrationVirtualRig, TwoMirrorsGiveLightPositions) {
  const Rendered r = Render(CentralSpheres(), 0.02, "central");
  const VirtualScene& scene = *r.scene;
  const FrameLoader load = [&](int i) -> StatusOr<cv::Mat> { return r.frames[i]; };
  auto result = CalibrateLights(r.names, load, r.ambient, &scene.intrinsics(), Options(scene));
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  ASSERT_TRUE(result->usable()) << result->message;
  ASSERT_EQ(result->spheres.spheres.size(), 3u);
  for (int index = 0; index < 3; ++index) {
    const DetectedSphere* s = Match(*result, scene, index);
    const auto truth = scene.SphereInImage(index);
    std::printf("measured virtual central %s sphere %d: centre error %.3f px, radius error %.3f px, residual %.3f px\n",
                SphereKindName(s->kind), index, (s->center_px - truth.center_px).norm(), s->radius_px - truth.radius_px,
                s->residual_px);
    EXPECT_EQ(SphereKindName(s->kind), scene.spheres()[index].kind);
    EXPECT_LT((s->center_px - truth.center_px).norm(), 0.1);
    EXPECT_NEAR(s->radius_px, truth.radius_px, 0.2);
  }
  const PositionErrors e = LightPositionErrors(*result, scene);
  std::printf(
      "measured virtual light positions (2 mirrors 70 mm apart): %d of %zu, mean error %.1f mm (%.1f%% of the "
      "distance), max %.1f mm (%.1f%%)\n",
      e.positions, result->lights.size(), 1000 * e.mean_m, 100 * e.mean_relative, 1000 * e.worst_m,
      100 * e.worst_relative);
  EXPECT_EQ(e.positions, 24);
  EXPECT_LT(e.mean_m, 0.03);

  // Issue 19's near-light bound (each LED within 2 % of its distance) against what limits the test
  // above: at the capture's exposure every mirror highlight is clipped (24-29 pixels at the clip
  // level), and the centroid of a clipped blob is off the specular point by up to 0.1 px, 0.1-0.4
  // degree of each reflected ray. The same calibration with the highlights taken from frames 300
  // times shorter (none clipped; the spheres detected on the normal frames) meets the bound: what
  // the capture needs to give near-light calibration is a short highlight frame per light.
  constexpr double kShort = 0.02 / 300;
  const cv::Mat short_ambient = RenderOne(scene, 0, kShort, 1000, "central-short");
  std::vector<cv::Mat> short_frames;
  for (const auto& led : scene.leds()) {
    short_frames.push_back(RenderOne(scene, 1ull << led.channel, kShort, 1001 + led.channel, "central-short"));
  }
  const FrameLoader load_short = [&](int i) -> StatusOr<cv::Mat> { return short_frames[i]; };
  auto unclipped = CalibrateLightsWithSpheres(r.names, load_short, short_ambient, &scene.intrinsics(), result->spheres,
                                              Options(scene));
  ASSERT_TRUE(unclipped.ok()) << unclipped.status().ToString();
  int clipped = 0;
  for (const auto& light : unclipped->lights) {
    for (const auto& mirror : light.mirrors) clipped += mirror.highlight.clipped_pixels > 0 ? 1 : 0;
  }
  int clipped_normal = 0;
  for (const auto& light : result->lights) {
    for (const auto& mirror : light.mirrors) clipped_normal += mirror.highlight.clipped_pixels > 0 ? 1 : 0;
  }
  const PositionErrors u = LightPositionErrors(*unclipped, scene);
  std::printf(
      "measured virtual light positions from unclipped highlights: %d of %zu, mean %.1f mm (%.2f%%), max %.1f mm "
      "(%.2f%%); %d of 48 highlights clipped (%d at the capture's exposure)\n",
      u.positions, unclipped->lights.size(), 1000 * u.mean_m, 100 * u.mean_relative, 1000 * u.worst_m,
      100 * u.worst_relative, clipped, clipped_normal);
  EXPECT_EQ(clipped_normal, 48);  // the premise: at the capture's exposure every highlight clips
  EXPECT_EQ(clipped, 0);
  EXPECT_EQ(u.positions, 24);
  EXPECT_LT(u.worst_relative, 0.02);  // the bound, for every LED (measured 1.33 %)
  EXPECT_LT(u.mean_relative, 0.01);   // measured 0.57 %
}

}  // namespace
}  // namespace m23
