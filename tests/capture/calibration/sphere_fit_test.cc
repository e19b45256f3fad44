// The geometric fits on synthetic points with known truth.
#include "capture/calibration/internal/sphere_fit.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "core/camera.h"

namespace m23 {
namespace {

TEST(SphereFit, CircleWithNoiseAndOutliers) {
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0, 0.1);
  std::uniform_real_distribution<double> junk(-30, 30);
  const Eigen::Vector2d center(123.4, 56.7);
  const double radius = 41.3;
  std::vector<Eigen::Vector2d> points;
  for (int k = 0; k < 360; ++k) {
    const double t = 2 * M_PI * k / 360;
    Eigen::Vector2d p = center + radius * Eigen::Vector2d(std::cos(t), std::sin(t));
    p += (k % 10 == 0) ? Eigen::Vector2d(junk(rng), junk(rng)) : Eigen::Vector2d(noise(rng), noise(rng));
    points.push_back(p);
  }
  const CircleFit fit = FitCircle(points);
  ASSERT_TRUE(fit.ok);
  EXPECT_NEAR(fit.center.x(), center.x(), 0.02);
  EXPECT_NEAR(fit.center.y(), center.y(), 0.02);
  EXPECT_NEAR(fit.radius, radius, 0.02);
  EXPECT_LT(fit.rms_residual, 0.15);
  EXPECT_GE(fit.inliers, 320);
  EXPECT_LE(fit.inliers, 330);
}

// A sphere off the optical axis: its outline is an ellipse; the tangent-cone fit recovers the
// centre's direction and the angular radius exactly, a circle fit in pixels does not.
TEST(SphereFit, TangentConeRecoversAnOffAxisSphere) {
  const CameraIntrinsics camera = CameraIntrinsics::FromFieldOfView(1024, 768, 40);
  const Eigen::Vector3d center(0.15, -0.1, 0.6);
  const double radius = 0.0125;
  const double distance = center.norm();
  const Eigen::Vector3d axis = center / distance;
  const double alpha = std::asin(radius / distance);
  const Eigen::Vector3d t1 = axis.unitOrthogonal(), t2 = axis.cross(t1);
  std::vector<Eigen::Vector3d> rays;
  std::vector<Eigen::Vector2d> pixels;
  for (int k = 0; k < 360; ++k) {
    const double t = 2 * M_PI * k / 360;
    const Eigen::Vector3d ray = std::cos(alpha) * axis + std::sin(alpha) * (std::cos(t) * t1 + std::sin(t) * t2);
    pixels.push_back(camera.Project(ray));
    rays.push_back(camera.Unproject(pixels.back()).normalized());
  }
  RobustFitOptions options;
  options.huber_scale = 0.3 / camera.fx;
  options.cutoff_min = 1.0 / camera.fx;
  const ConeFit cone = FitTangentCone(rays, options);
  ASSERT_TRUE(cone.ok);
  EXPECT_LT(std::acos(std::min(1.0, cone.axis.dot(axis))), 1e-7);
  EXPECT_NEAR(cone.half_angle_rad, alpha, 1e-8);
  const Eigen::Vector2d truth_px = camera.Project(center);
  EXPECT_LT((camera.Project(cone.axis) - truth_px).norm(), 1e-4);
  // The circle through the ellipse is off by a visible amount.
  const CircleFit circle = FitCircle(pixels);
  std::printf("measured off-axis outline: circle centre off the projected centre by %.3f px, residual %.3f px\n",
              (circle.center - truth_px).norm(), circle.rms_residual);
  EXPECT_GT((circle.center - truth_px).norm(), 0.05);
}

TEST(SphereFit, RaySphereAndReflection) {
  const Eigen::Vector3d center(0, 0, 1);
  const auto t = IntersectRaySphere(Eigen::Vector3d::UnitZ(), center, 0.5);
  ASSERT_TRUE(t);
  EXPECT_NEAR(*t, 0.5, 1e-12);
  EXPECT_FALSE(IntersectRaySphere(Eigen::Vector3d(1, 0, 1).normalized(), center, 0.5));
  // Looking straight at the front of a mirror: the light is behind the camera.
  const Eigen::Vector3d l = ReflectViewRay(Eigen::Vector3d::UnitZ(), Eigen::Vector3d(0, 0, -1));
  EXPECT_NEAR((l - Eigen::Vector3d(0, 0, -1)).norm(), 0, 1e-12);
  // 45 degrees: the normal halfway between the reversed view ray and the light.
  const Eigen::Vector3d n = Eigen::Vector3d(1, 0, -1).normalized();
  EXPECT_NEAR((ReflectViewRay(Eigen::Vector3d::UnitZ(), n) - Eigen::Vector3d(1, 0, 0)).norm(), 0, 1e-12);
}

TEST(SphereFit, ClosestPointToLines) {
  const Eigen::Vector3d p(0.2, -0.3, 0.1);
  std::vector<Eigen::Vector3d> origins = {{0, 0, 0.6}, {0.1, 0, 0.6}, {-0.05, 0.02, 0.55}};
  std::vector<Eigen::Vector3d> directions;
  for (const auto& o : origins) directions.push_back((p - o).normalized());
  double rms = 1;
  const auto q = ClosestPointToLines(origins, directions, &rms);
  ASSERT_TRUE(q);
  EXPECT_LT((*q - p).norm(), 1e-9);
  EXPECT_LT(rms, 1e-9);
  // Parallel lines: no point.
  EXPECT_FALSE(ClosestPointToLines({{0, 0, 0}, {1, 0, 0}}, {{0, 0, 1}, {0, 0, 1}}, &rms));
}

}  // namespace
}  // namespace m23
