#include "core/camera.h"

#include <gtest/gtest.h>

#include <random>

namespace m23 {
namespace {

CameraIntrinsics DistortedCamera() {
  CameraIntrinsics k;
  k.width = 640;
  k.height = 480;
  k.fx = 800;
  k.fy = 790;
  k.cx = 321.5;
  k.cy = 238.25;
  k.distortion = {-0.12, 0.03, 0.001, -0.0005, 0.0};
  return k;
}

TEST(Camera, ProjectUnprojectRoundTripWithDistortion) {
  const CameraIntrinsics k = DistortedCamera();
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-0.3, 0.3), z(0.5, 5);
  for (int i = 0; i < 200; ++i) {
    const Eigen::Vector3d x(u(rng), u(rng), 1.0);
    const Eigen::Vector3d point = x * z(rng);
    const Eigen::Vector2d pixel = k.Project(point);
    const Eigen::Vector3d ray = k.Unproject(pixel);
    EXPECT_NEAR(ray.x(), x.x(), 1e-6);
    EXPECT_NEAR(ray.y(), x.y(), 1e-6);
  }
}

TEST(Camera, PinholeProjectionMatchesFormula) {
  CameraIntrinsics k = CameraIntrinsics::FromFieldOfView(101, 51, 90.0);
  EXPECT_NEAR(k.fx, 50.5, 1e-12);  // tan(45) = 1: half width over focal length
  EXPECT_NEAR(k.cx, 50, 1e-12);
  const Eigen::Vector2d p = k.Project({0.5, -0.25, 2.0});
  EXPECT_NEAR(p.x(), 50 + 50.5 * 0.25, 1e-12);
  EXPECT_NEAR(p.y(), 25 - 50.5 * 0.125, 1e-12);
  const auto rays = k.PixelRays();
  ASSERT_EQ(rays.size(), 101u * 51u);
  EXPECT_NEAR(rays[0].x(), -50 / 50.5, 1e-12);
}

// Project (one point, without vectors when there is no distortion) is ProjectMany's point.
TEST(Camera, ProjectIsProjectManysPoint) {
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(-0.4, 0.4), z(0.5, 5);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 100; ++i) points.push_back(Eigen::Vector3d(u(rng), u(rng), 1.0) * z(rng));
  for (const CameraIntrinsics& k : {CameraIntrinsics::FromFieldOfView(640, 480, 50), DistortedCamera()}) {
    const std::vector<Eigen::Vector2d> many = k.ProjectMany(points);
    ASSERT_EQ(many.size(), points.size());
    for (size_t i = 0; i < points.size(); ++i) EXPECT_EQ(k.Project(points[i]), many[i]) << i;
  }
}

TEST(Camera, ScaledKeepsRaysThroughPixelCorners) {
  const CameraIntrinsics k = CameraIntrinsics::FromFieldOfView(640, 480, 50);
  const CameraIntrinsics half = k.Scaled(0.5);
  EXPECT_EQ(half.width, 320);
  // The top-left corner of the image (-0.5, -0.5) sees the same ray at both scales.
  const Eigen::Vector3d a = k.Unproject({-0.5, -0.5}), b = half.Unproject({-0.5, -0.5});
  EXPECT_LT((a - b).norm(), 1e-12);
}

TEST(Camera, JsonRoundTripAndFieldErrors) {
  const CameraIntrinsics k = DistortedCamera();
  const auto back = CameraIntrinsicsFromJson(CameraIntrinsicsToJson(k), "camera.json");
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(back->width, k.width);
  EXPECT_EQ(back->distortion, k.distortion);
  Json bad = CameraIntrinsicsToJson(k);
  bad["fx"] = -3;
  EXPECT_EQ(CameraIntrinsicsFromJson(bad, "camera.json").status().message(),
            "camera.json: fx: must be a positive focal length in pixels");
  bad = CameraIntrinsicsToJson(k);
  bad["width"] = "wide";
  EXPECT_NE(CameraIntrinsicsFromJson(bad, "camera.json").status().message().find("'width' has the wrong type"),
            std::string::npos);
}

}  // namespace
}  // namespace m23
