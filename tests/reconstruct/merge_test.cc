#include "reconstruct/merge.h"

#include <gtest/gtest.h>

#include <cstdio>

#include "core/file_util.h"
#include "reconstruct/evaluation.h"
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

// The rule the enhancement's targets follow: a blend's face normals, weighted down where no map
// saw the face, and no weights at all at full weight.
TEST(Merge, TargetsOfBlendWeighDownTheFacesNoMapSaw) {
  BlendResult blend;
  blend.face_normals = {Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(), Eigen::Vector3d::UnitZ()};
  blend.views_per_face = {2, 0, 1};
  const FaceTargets weighted = TargetsOfBlend(blend, 0.3);
  ASSERT_EQ(weighted.weights.size(), 3u);
  EXPECT_EQ(weighted.weights[0], 1.0);
  EXPECT_EQ(weighted.weights[1], 0.3);
  EXPECT_EQ(weighted.weights[2], 1.0);
  EXPECT_EQ(weighted.normals, blend.face_normals);
  const FaceTargets full = TargetsOfBlend(blend, 1.0);
  EXPECT_TRUE(full.weights.empty());
  EXPECT_EQ(full.normals, blend.face_normals);
}

// Why (docs/algorithms.md, Enhancement, Faces no map saw): six views of the armadillo leave
// strips beside what they see, and the faces there, held at full weight to the mesh's own normals,
// lag behind their seen neighbours. Weighted down they follow them closer to the truth, and the
// seen faces gain too. The pipeline's defaults at the true poses, measured against the truth
// (SplitErrorBySeen).
TEST(Merge, FacesNoMapSawWeighedDownComeCloserToTheTruth) {
  M23_REQUIRE_SHARED_DATA(path, "meshes/armadillo.obj");
  SimulateOptions o;
  o.scene = path.string();
  o.views = 6;  // 1024x768, the paper protocol's maps: about a pixel per face
  auto scene = Simulate(o);
  ASSERT_TRUE(scene.ok()) << scene.status().ToString();
  std::vector<ViewInput> views = ToViewInputs(*scene);
  ASSERT_TRUE(StartFromTruePoses(&views).ok());
  MergeOptions options;
  options.skip_alignment = true;
  auto split_of = [&](double weight) -> SeenSplit {
    MergeOptions merge = options;
    merge.unseen_face_weight = weight;
    auto merged = RunMergePipeline(scene->coarse, views, merge);
    EXPECT_TRUE(merged.ok()) << merged.status().ToString();
    if (!merged.ok()) return {};
    auto seen = SeenTruthVertices(scene->truth, merged->first_mesh, merged->first_blend.views_per_face);
    EXPECT_TRUE(seen.ok()) << seen.status().ToString();
    if (!seen.ok()) return {};
    auto split = SplitErrorBySeen(merged->mesh, scene->truth, *seen);
    EXPECT_TRUE(split.ok()) << split.status().ToString();
    return split.ok() ? *split : SeenSplit{};
  };
  const SeenSplit full = split_of(1.0), down = split_of(0.3);
  std::printf("unseen %.3f%% of the vertices: rms %.6f -> %.6f; seen %.6f -> %.6f\n", 100 * full.unseen_vertex_fraction,
              full.unseen_rms_over_radius, down.unseen_rms_over_radius, full.seen_rms_over_radius,
              down.seen_rms_over_radius);
  // Measured (2026-12-25): 5.0% of the vertices unseen; their rms 0.00388 -> 0.00371 of the radius,
  // the seen ones' 0.00153 -> 0.00147, both 4.4% lower. Asked: at least 2% lower in both.
  ASSERT_GT(full.unseen_vertex_fraction, 0.02);
  EXPECT_LT(down.unseen_rms_over_radius, 0.98 * full.unseen_rms_over_radius);
  EXPECT_LT(down.seen_rms_over_radius, 0.98 * full.seen_rms_over_radius);
}

}  // namespace
}  // namespace m23
