#include "core/geometry.h"

#include <gtest/gtest.h>

#include <random>

namespace m23 {
namespace {

TEST(Geometry, LookAtPutsTargetOnOpticalAxisWithUpUp) {
  const Eigen::Vector3d eye(3, 1, 2), target(0.5, -0.2, 0.1);
  const Rigid3d cam_from_world = LookAt(eye, target, Eigen::Vector3d::UnitY());
  const Eigen::Vector3d target_in_cam = cam_from_world * target;
  EXPECT_NEAR(target_in_cam.x(), 0, 1e-12);
  EXPECT_NEAR(target_in_cam.y(), 0, 1e-12);
  EXPECT_NEAR(target_in_cam.z(), (target - eye).norm(), 1e-12);
  EXPECT_NEAR((cam_from_world * eye).norm(), 0, 1e-12);
  // A point above the target (world +y) appears above the centre: image y is negative.
  EXPECT_LT((cam_from_world * (target + Eigen::Vector3d::UnitY())).y(), 0);
  EXPECT_NEAR(cam_from_world.RotationMatrix().determinant(), 1, 1e-12);
}

TEST(Geometry, InverseAndCompositionAreConsistent) {
  std::mt19937 rng(3);
  std::normal_distribution<double> g;
  for (int i = 0; i < 20; ++i) {
    const Rigid3d a(QuaternionFromAxisAngle({g(rng), g(rng), g(rng)}), {g(rng), g(rng), g(rng)});
    const Eigen::Vector3d x(g(rng), g(rng), g(rng));
    EXPECT_LT((a.Inverse() * (a * x) - x).norm(), 1e-12);
    EXPECT_LT(((a * a.Inverse()) * x - x).norm(), 1e-12);
  }
}

TEST(Geometry, RotationDifferenceAndAngles) {
  const Eigen::Quaterniond q = QuaternionFromAxisAngle(Eigen::Vector3d(0, 0, 1) * (5.0 * M_PI / 180));
  EXPECT_NEAR(RotationDifferenceDeg(Eigen::Quaterniond::Identity(), q), 5.0, 1e-9);
  EXPECT_NEAR(AngleBetweenDeg({1, 0, 0}, {1, 1e-6, 0}), 1e-6 * 180 / M_PI, 1e-12);  // accurate when small
  EXPECT_NEAR(AngleBetweenDeg({1, 0, 0}, {-1, 0, 0}), 180, 1e-9);
}

TEST(Geometry, PoseJsonRoundTripAndRejectsNonRotation) {
  const Rigid3d pose(QuaternionFromAxisAngle({0.1, -0.2, 0.3}), {1, 2, 3});
  const auto back = Rigid3dFromJson(Rigid3dToJson(pose), "pose.json");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_LT(RotationDifferenceDeg(back->rotation, pose.rotation), 1e-9);
  EXPECT_LT((back->translation - pose.translation).norm(), 1e-12);

  Json bad = Rigid3dToJson(pose);
  bad["rotation"][0][0] = 2.0;
  const auto rejected = Rigid3dFromJson(bad, "pose.json");
  EXPECT_EQ(rejected.status().code(), StatusCode::kInvalidInput);
  EXPECT_NE(rejected.status().message().find("pose.json: 'rotation' is not a rotation"), std::string::npos);
  Json missing = Rigid3dToJson(pose);
  missing.erase("translation");
  EXPECT_EQ(Rigid3dFromJson(missing, "pose.json").status().message(), "pose.json: missing field 'translation'");
}

}  // namespace
}  // namespace m23
