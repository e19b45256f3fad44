#include "reconstruct/pose_init.h"

#include <gtest/gtest.h>

#include <random>

#include "core/file_util.h"
#include "reconstruct/merge.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {

struct Picked {
  CameraIntrinsics camera = CameraIntrinsics::FromFieldOfView(1024, 768, 40);
  Rigid3d truth = LookAt({0.3, -0.2, 4.0}, {0, 0, 0}, Eigen::Vector3d::UnitY());
  std::vector<PointCorrespondence> points;
};

// `count` points on a unit object, seen by `truth`, picked with Gaussian noise of `noise_px`.
Picked PickPoints(int count, double noise_px, uint32_t seed) {
  Picked p;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::normal_distribution<double> g(0, noise_px);
  for (int i = 0; i < count; ++i) {
    const Eigen::Vector3d x(u(rng), u(rng), u(rng));
    p.points.push_back({p.camera.Project(p.truth * x) + Eigen::Vector2d(g(rng), g(rng)), x});
  }
  return p;
}

TEST(PoseFromPoints, RecoversThePoseFromPickedPoints) {
  const Sphere object{{0, 0, 0}, std::sqrt(3.0)};
  // Four exact picks and eight picks with 1 px of noise per axis, as a user clicks them.
  for (const auto& [count, noise, max_rot_deg, max_trans_frac] :
       std::vector<std::tuple<int, double, double, double>>{{4, 0.0, 1e-6, 1e-8}, {8, 1.0, 0.5, 0.01}}) {
    const Picked p = PickPoints(count, noise, 3);
    auto pose = SolvePoseFromPoints(p.points, p.camera);
    ASSERT_TRUE(pose.ok()) << pose.status().ToString();
    const PoseError error = ComparePoses(pose->cam_from_world, p.truth, object);
    EXPECT_LT(error.rotation_deg, max_rot_deg) << count << " points";
    EXPECT_LT(error.translation_frac, max_trans_frac) << count << " points";
    // The residual of a 6-parameter fit is below the picks' own 2D noise, sqrt(2) noise; 2x margin.
    EXPECT_LT(pose->rms_reprojection_px, 2 * std::sqrt(2.0) * noise + 1e-6) << count << " points";
  }
}

TEST(PoseFromPoints, TooFewOrCollinearPointsAreRefused) {
  Picked p = PickPoints(3, 0, 1);
  EXPECT_NE(SolvePoseFromPoints(p.points, p.camera).status().message().find("3 correspondences, at least 4 needed"),
            std::string::npos);
  for (int i = 0; i < 5; ++i) {
    const Eigen::Vector3d x(0.2 * i, 0.1 * i, -0.05 * i);
    p.points.push_back({p.camera.Project(p.truth * x), x});
  }
  p.points.erase(p.points.begin(), p.points.begin() + 3);
  EXPECT_NE(SolvePoseFromPoints(p.points, p.camera).status().message().find("on one line"), std::string::npos);
}

TEST(PoseFromPoints, FileErrorsNameTheViewAndEntry) {
  const auto dir = testing::MakeTempDir("pose_init");
  ASSERT_TRUE(WriteFileAtomic(dir / "points.json", R"({"000": [{"pixel": [1, 2], "point": [1, 2]}]})").ok());
  const auto read = ReadPointCorrespondences(dir / "points.json");
  ASSERT_FALSE(read.ok());
  EXPECT_NE(read.status().message().find("view 000 entry 0: 'point' must be [x, y, z]"), std::string::npos)
      << read.status().message();
  const Picked p = PickPoints(5, 0, 2);
  Json list = Json::array();
  for (const auto& c : p.points)
    list.push_back({{"pixel", {c.pixel.x(), c.pixel.y()}}, {"point", {c.point.x(), c.point.y(), c.point.z()}}});
  ASSERT_TRUE(WriteJsonFile(dir / "good.json", Json{{"000", list}}).ok());
  const auto good = ReadPointCorrespondences(dir / "good.json");
  ASSERT_TRUE(good.ok()) << good.status().ToString();
  ASSERT_EQ(good->at("000").size(), 5u);
  EXPECT_NEAR((good->at("000")[4].pixel - p.points[4].pixel).norm(), 0.0, 1e-9);
}

}  // namespace
}  // namespace m23
