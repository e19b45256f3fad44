// The virtual rig's renderer against closed-form radiometry: a Lambertian sphere's radiance,
// the mirror's highlight where the law of reflection puts it, darkness with no LED lit, and the
// sensor's mean and noise.
#include "capture/virtual/scene.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <opencv2/imgcodecs.hpp>
#include <random>

#include "core/file_util.h"
#include "tests/testing/testing.h"

namespace m23::virtual_rig {
namespace {

using Eigen::Vector3d;

// A small scene: the procedural sphere as the object, quick to build and render.
VirtualSceneOptions SmallOptions() {
  VirtualSceneOptions o;
  o.object = "sphere";
  o.width_px = 320;
  o.height_px = 240;
  o.focal_px = 750;
  o.samples_per_pixel = 1;
  o.blur_sigma_px = 0;
  return o;
}

std::unique_ptr<VirtualScene> MakeScene(const VirtualSceneOptions& o) {
  auto scene = VirtualScene::Create(o);
  EXPECT_TRUE(scene.ok()) << scene.status().message();
  return std::move(scene).value();
}

// The pixel-centre ray through (x, y), as the renderer casts it with one sample per pixel.
Vector3d Ray(const VirtualScene& scene, int x, int y) {
  return scene.intrinsics().Unproject({double(x), double(y)});
}

TEST(VirtualScene, MatteSphereIsLambertianUnderANearPointLight) {
  const auto scene = MakeScene(SmallOptions());
  const SphereTarget& matte = scene->spheres()[1];
  ASSERT_EQ(matte.kind, "matte");
  const SphereImage image = scene->SphereInImage(1);
  const int channel = 5;
  const cv::Mat radiance = scene->RenderRadiance(0, 1ull << channel);
  const VirtualLed& led = *scene->Led(channel);
  const double peak =
      matte.reflectance / std::numbers::pi * led.intensity / (led.position_in_cam - matte.center_in_cam).squaredNorm();
  int checked = 0;
  double worst = 0;
  for (int y = int(image.center_px.y() - image.radius_px); y <= int(image.center_px.y() + image.radius_px); ++y) {
    for (int x = int(image.center_px.x() - image.radius_px); x <= int(image.center_px.x() + image.radius_px); ++x) {
      const Vector3d d = Ray(*scene, x, y);
      // Ray-sphere intersection, nearest root.
      const double b = -d.dot(matte.center_in_cam),
                   c = matte.center_in_cam.squaredNorm() - matte.radius_m * matte.radius_m;
      const double a = d.squaredNorm(), disc = b * b - a * c;
      if (disc <= 0) continue;
      const double t = (-b - std::sqrt(disc)) / a;
      const Vector3d p = t * d, n = (p - matte.center_in_cam).normalized();
      if (n.dot(-d.normalized()) < 0.2) continue;  // stay off the limb (pixels straddle it)
      const Vector3d to_led = led.position_in_cam - p;
      const double cosine = n.dot(to_led.normalized());
      const double expected =
          matte.reflectance / std::numbers::pi * led.intensity * std::max(0.0, cosine) / to_led.squaredNorm();
      const float got = radiance.at<cv::Vec3f>(y, x)[1];
      worst = std::max(worst, std::abs(got - expected) / peak);
      ++checked;
    }
  }
  EXPECT_GT(checked, 200);
  // Float rounding and the 1 um offset of shadow-ray origins only.
  EXPECT_LT(worst, 1e-5) << "error of the matte sphere's radiance, relative to its peak";
}

TEST(VirtualScene, MirrorHighlightIsWhereTheLawOfReflectionPutsIt) {
  VirtualSceneOptions o = SmallOptions();
  const auto scene = MakeScene(o);
  const SphereTarget& mirror = scene->spheres()[0];
  ASSERT_EQ(mirror.kind, "mirror");
  for (int channel : {0, 7, 14, 20}) {
    const cv::Mat radiance = scene->RenderRadiance(0, 1ull << channel);
    const Vector3d led = scene->Led(channel)->position_in_cam;
    // Intensity-weighted centroid of the highlight on the mirror.
    const SphereImage image = scene->SphereInImage(0);
    double sw = 0, sx = 0, sy = 0;
    for (int y = int(image.center_px.y() - image.radius_px) - 1; y <= int(image.center_px.y() + image.radius_px) + 1;
         ++y) {
      for (int x = int(image.center_px.x() - image.radius_px) - 1; x <= int(image.center_px.x() + image.radius_px) + 1;
           ++x) {
        // Only pixels well inside the mirror's outline (the backdrop around it is lit too).
        const Vector3d d = Ray(*scene, x, y).normalized();
        const double angle = std::acos(d.dot(mirror.center_in_cam.normalized()));
        if (angle > 0.95 * std::asin(mirror.radius_m / mirror.center_in_cam.norm())) continue;
        const double w = radiance.at<cv::Vec3f>(y, x)[1];
        sw += w;
        sx += w * x;
        sy += w * y;
      }
    }
    ASSERT_GT(sw, 0) << "no highlight for channel " << channel;
    // The camera ray through the centroid, reflected off the sphere, must point at the LED.
    const Vector3d d = scene->intrinsics().Unproject({sx / sw, sy / sw}).normalized();
    const double b = -d.dot(mirror.center_in_cam);
    const double t = -b - std::sqrt(b * b - (mirror.center_in_cam.squaredNorm() - mirror.radius_m * mirror.radius_m));
    const Vector3d p = t * d, m = (p - mirror.center_in_cam).normalized();
    const Vector3d r = d - 2 * d.dot(m) * m;
    const double error_deg = std::acos(std::min(1.0, r.dot((led - p).normalized()))) * 180 / std::numbers::pi;
    // One hundredth of a pixel on this 15.6-pixel ball is about 0.07 degrees of reflected ray.
    EXPECT_LT(error_deg, 0.07) << "channel " << channel;
  }
}

TEST(VirtualScene, NoLedLitIsDarkAndTheSensorShowsOnlyItsBlackLevel) {
  const auto scene = MakeScene(SmallOptions());
  const cv::Mat radiance = scene->RenderRadiance(1, 0);
  double lo, hi;
  cv::minMaxLoc(radiance.reshape(1), &lo, &hi);
  EXPECT_EQ(hi, 0.0);
  const cv::Mat counts = scene->Expose(radiance, 1.0 / 30, 3);
  const cv::Scalar mean = cv::mean(counts);
  EXPECT_NEAR(mean[0], scene->options().black_level, 0.1);
}

TEST(VirtualScene, SensorMeanAndNoiseFollowTheModel) {
  VirtualSceneOptions o = SmallOptions();
  const auto scene = MakeScene(o);
  const double radiance_value = 0.05, exposure_s = 0.1;
  const cv::Mat flat(200, 200, CV_32FC3, cv::Scalar::all(radiance_value));
  const cv::Mat counts = scene->Expose(flat, exposure_s, 1);
  cv::Scalar mean, stddev;
  cv::meanStdDev(counts.reshape(1), mean, stddev);
  const double signal = radiance_value * o.gain_counts * exposure_s;  // 1000 counts
  EXPECT_NEAR(mean[0], signal + o.black_level, 0.005 * signal);
  const double expected_sigma = std::sqrt(signal / o.electrons_per_count + o.read_noise_counts * o.read_noise_counts);
  EXPECT_NEAR(stddev[0], expected_sigma, 0.03 * expected_sigma);
  // Saturation clips at the white level.
  const cv::Mat bright = scene->Expose(cv::Mat(10, 10, CV_32FC3, cv::Scalar::all(100.0)), 1.0, 2);
  double lo, hi;
  cv::minMaxLoc(bright.reshape(1), &lo, &hi);
  EXPECT_EQ(lo, o.white_level);
}

TEST(VirtualScene, ObjectCastsAShadowOnTheBackdrop) {
  VirtualSceneOptions o = SmallOptions();
  o.backdrop_albedo = 0.5;
  const auto scene = MakeScene(o);
  const Vector3d c(0, 0, o.object_distance_m);  // the object: the procedural sphere, radius 0.05
  for (int channel : {3, 9}) {
    const Vector3d led = scene->Led(channel)->position_in_cam;
    const cv::Mat radiance = scene->RenderRadiance(0, 1ull << channel);
    int shadowed = 0, lit = 0;
    for (int y = 0; y < o.height_px; y += 2) {
      for (int x = 0; x < o.width_px; x += 2) {
        const Vector3d d = Ray(*scene, x, y);
        const Vector3d p = (o.backdrop_z_m / d.z()) * d;  // backdrop point on this ray
        // Skip pixels where the object or a sphere is in front of the backdrop (with a margin:
        // the procedural sphere is a polyhedron inside its bounding sphere).
        auto near_ray = [&](const Vector3d& center, double radius) {
          const Vector3d u = d.normalized();
          return (center - center.dot(u) * u).norm() < radius * 1.05;
        };
        bool covered = near_ray(c, 0.05);
        for (const SphereTarget& s : scene->spheres()) covered |= near_ray(s.center_in_cam, s.radius_m);
        if (covered) continue;
        // Distance of the segment p -> LED from the object's centre, and from the spheres'.
        auto segment_miss = [&](const Vector3d& center) {
          const Vector3d seg = led - p;
          const double s = std::clamp((center - p).dot(seg) / seg.squaredNorm(), 0.0, 1.0);
          return (p + s * seg - center).norm();
        };
        double sphere_miss = 1e9;
        for (const SphereTarget& s : scene->spheres())
          sphere_miss = std::min(sphere_miss, segment_miss(s.center_in_cam) - s.radius_m);
        const double miss = segment_miss(c);
        const float value = radiance.at<cv::Vec3f>(y, x)[1];
        if (miss < 0.045) {
          ++shadowed;
          EXPECT_EQ(value, 0.0f) << "backdrop pixel " << x << "," << y << " should be in the object's shadow";
        } else if (miss > 0.055 && sphere_miss > 0.002) {
          ++lit;
          EXPECT_GT(value, 0.0f) << "backdrop pixel " << x << "," << y << " should be lit";
        }
      }
    }
    EXPECT_GT(shadowed, 20) << "channel " << channel;
    EXPECT_GT(lit, 1000) << "channel " << channel;
  }
}

TEST(VirtualScene, BadOptionsNameTheField) {
  VirtualSceneOptions o = SmallOptions();
  o.rings[1].first_channel = 5;  // overlaps ring 0's 0..11
  EXPECT_NE(VirtualScene::Create(o).status().message().find("virtual.rings[1].first_channel"), std::string::npos);
  o = SmallOptions();
  o.spheres[0].kind = "chrome";
  EXPECT_NE(VirtualScene::Create(o).status().message().find("virtual.spheres[0].kind"), std::string::npos);
  o = SmallOptions();
  o.led_intensities = {1.0, 2.0};
  EXPECT_NE(VirtualScene::Create(o).status().message().find("virtual.led_intensities"), std::string::npos);
  o = SmallOptions();
  o.views = 0;  // a bound of the table
  EXPECT_EQ(VirtualScene::Create(o).status().message(), "virtual.views: must be in [1, 360], got 0");
  o = SmallOptions();
  o.white_level = o.black_level;  // a rule across fields
  EXPECT_EQ(VirtualScene::Create(o).status().message(), "virtual.white_level: expected more than black_level");
}

// Issue 16: the truth is written aside and moved into place whole, so a second write replaces the
// first (nothing stale stays), and a truth/ that leads out of the session is refused before
// anything is written: the files over there stay as they were.
TEST(VirtualScene, TruthReplacesItselfWholeAndNeverWritesThroughALinkOut) {
  VirtualSceneOptions o = SmallOptions();
  o.views = 1;
  const auto scene = MakeScene(o);
  namespace fs = std::filesystem;
  const fs::path root = m23::testing::MakeTempDir("truth");
  const fs::path session = root / "session";
  ASSERT_TRUE(scene->WriteTruth(session).ok());
  ASSERT_TRUE(fs::exists(session / "truth" / "scene.json"));
  ASSERT_TRUE(WriteFileAtomic(session / "truth" / "stale.txt", "from an earlier run").ok());
  ASSERT_TRUE(scene->WriteTruth(session).ok());
  EXPECT_FALSE(fs::exists(session / "truth" / "stale.txt"));
  EXPECT_TRUE(fs::exists(session / "truth" / "views" / "000" / "normals.exr"));

  const fs::path outside = root / "someone-elses";
  ASSERT_TRUE(WriteFileAtomic(outside / "scene.json", "someone's file").ok());
  fs::remove_all(session / "truth");
  fs::create_directory_symlink(outside, session / "truth");
  const Status refused = scene->WriteTruth(session);
  EXPECT_EQ(refused.code(), StatusCode::kInvalidInput) << refused.ToString();
  EXPECT_NE(refused.message().find("outside"), std::string::npos) << refused.message();
  EXPECT_EQ(*ReadTextFile(outside / "scene.json"), "someone's file");
  EXPECT_EQ(std::distance(fs::directory_iterator(outside), fs::directory_iterator()), 1);
  EXPECT_TRUE(fs::is_symlink(session / "truth"));
}

}  // namespace
}  // namespace m23::virtual_rig
