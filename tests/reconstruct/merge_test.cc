#include "reconstruct/merge.h"

#include <gtest/gtest.h>

#include "core/file_util.h"
#include "reconstruct/synthetic.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {
namespace fs = std::filesystem;

TEST(Merge, ReadViewsErrorsNameTheFile) {
  const fs::path dir = testing::MakeTempDir("merge");
  EXPECT_EQ(ReadViews(dir / "absent").status().code(), StatusCode::kNotFound);
  EXPECT_NE(ReadViews(dir).status().message().find("no view directories"), std::string::npos);

  SimulateOptions o;
  o.scene = "sphere";
  o.level = 3;
  o.views = 1;
  o.width = 80;
  o.height = 60;
  auto scene = Simulate(o);
  ASSERT_TRUE(scene.ok());
  ASSERT_TRUE(WriteSyntheticScene(*scene, o, dir / "scene").ok());
  auto views = ReadViews(dir / "scene" / "views");
  ASSERT_TRUE(views.ok()) << views.status().ToString();
  ASSERT_EQ(views->size(), 1u);
  EXPECT_TRUE(views->at(0).camera.cam_from_world_true.has_value());

  // A camera.json that disagrees with its map's size.
  auto camera = ReadJsonFile(dir / "scene/views/000/camera.json");
  ASSERT_TRUE(camera.ok());
  (*camera)["intrinsics"]["width"] = 81;
  ASSERT_TRUE(WriteJsonFile(dir / "scene/views/000/camera.json", *camera).ok());
  EXPECT_NE(ReadViews(dir / "scene" / "views").status().message().find("the map is 80x60 but camera.json says 81x60"),
            std::string::npos);
}

TEST(Merge, PoseErrorOfAKnownMotion) {
  const Sphere sphere{{1, 2, 3}, 2.0};
  const Rigid3d truth = LookAt({0, 0, 10}, sphere.center, Eigen::Vector3d::UnitY());
  const Eigen::Quaterniond r = QuaternionFromAxisAngle(Eigen::Vector3d(0, 1, 0) * (0.5 * M_PI / 180));
  const Rigid3d motion(r, sphere.center - r * sphere.center + Eigen::Vector3d(0.004, 0, 0));
  const PoseError error = ComparePoses(truth * motion, truth, sphere);
  EXPECT_NEAR(error.rotation_deg, 0.5, 1e-9);
  EXPECT_NEAR(error.translation_frac, 0.004 / 4.0, 1e-12);
}

// Every view starts from its true pose; the error names a view that has none.
TEST(Merge, StartFromTruePosesNamesAViewWithoutOne) {
  const Rigid3d truth = LookAt({0, 0, 10}, Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitY());
  const Rigid3d init = LookAt({0, 1, 10}, Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitY());
  std::vector<ViewInput> views(2);
  views[0].name = "000";
  views[0].camera.cam_from_world_init = init;
  views[0].camera.cam_from_world_true = truth;
  views[1] = views[0];
  views[1].name = "001";
  ASSERT_TRUE(StartFromTruePoses(&views).ok());
  for (const ViewInput& v : views)
    EXPECT_LT((v.camera.cam_from_world_init.translation - truth.translation).norm(), 1e-12) << v.name;
  views[1].camera.cam_from_world_true.reset();
  const Status missing = StartFromTruePoses(&views);
  EXPECT_EQ(missing.code(), StatusCode::kInvalidInput);
  EXPECT_NE(missing.message().find("view 001 has no true pose"), std::string::npos) << missing.message();
}

// The default number of passes follows the views: kIndependentViewPasses (three) when each view
// is aligned on its own (the later ones re-align on the enhanced mesh), one when the rig ties them
// or the poses are given; a number set is run as it is. Counted from what the pipeline ran.
TEST(Merge, DefaultPassesFollowTheViews) {
  SimulateOptions o;
  o.scene = "bumpy";
  o.level = 3;
  o.views = 2;
  o.width = 96;
  o.height = 72;
  o.init_rot_deg = 2.0;
  o.init_trans_frac = 0.01;
  auto scene = Simulate(o);
  ASSERT_TRUE(scene.ok());
  const std::vector<ViewInput> views = ToViewInputs(*scene);
  MergeOptions options;
  options.enhancement.iterations = 1;
  options.snapping.enabled = false;
  EXPECT_EQ(options.passes, 0);
  auto passes_run = [&](const std::vector<ViewInput>& input, const MergeOptions& merge) -> int {
    auto merged = RunMergePipeline(scene->coarse, input, merge);
    EXPECT_TRUE(merged.ok()) << merged.status().ToString();
    return merged.ok() ? static_cast<int>(merged->passes.size()) : -1;
  };
  EXPECT_EQ(passes_run(views, options), MergeOptions::kIndependentViewPasses);
  std::vector<ViewInput> tied = views;
  for (ViewInput& v : tied) v.camera.tied = true;
  EXPECT_EQ(passes_run(tied, options), 1);
  MergeOptions given = options;
  given.skip_alignment = true;
  EXPECT_EQ(passes_run(views, given), 1);
  MergeOptions two = options;
  two.passes = 2;
  EXPECT_EQ(passes_run(tied, two), 2);
}

}  // namespace
}  // namespace m23
