#include "reconstruct/alignment.h"

#include <gtest/gtest.h>

#include <iostream>

#include "reconstruct/blending.h"
#include "reconstruct/merge.h"
#include "reconstruct/synthetic.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {

SimulateOptions Scene() {
  SimulateOptions o;
  o.scene = "bumpy";
  o.level = 5;
  o.views = 2;
  o.width = 240;
  o.height = 180;
  o.noise_deg = 1.0;
  o.init_rot_deg = 3.0;
  o.init_trans_frac = 0.02;
  o.seed = 5;
  o.map_normals = "smooth";  // what the alignment renders by default: the truth then meets its maps exactly
  return o;
}

// The alignment of the scenes above (3 degrees, 0.02 of the size), at full resolution.
AlignmentOptions FromSmallErrors() {
  AlignmentOptions options;
  options.initial_rot_deg = 3.0;
  options.initial_trans_frac = 0.02;
  options.finest_level = 0;
  return options;
}

void KeepWorst(const PoseError& error, PoseError* worst) {
  worst->rotation_deg = std::max(worst->rotation_deg, error.rotation_deg);
  worst->translation_frac = std::max(worst->translation_frac, error.translation_frac);
}

// A rough surface seen head-on: a sawtooth whose facets tilt 60 and 20 degrees the two ways, of
// equal length, so 8 and 15 pixels wide. Its mean plane (the normal of the facets' summed areas)
// tilts 20.06 degrees; averaged pixel by pixel its normals tilt only 5.67 degrees, leaning toward
// the viewer because the steep facet covers few pixels for its area. The low-pass weighted by
// surface area gives the mean plane; weighted by image area, the lean.
TEST(Alignment, SurfaceWeightedLowPassGivesTheMeanPlaneOfARoughSurface) {
  const CameraIntrinsics camera = CameraIntrinsics::FromFieldOfView(400, 60, 1.0);  // rays within 0.5 deg of z
  const double a1 = 60 * M_PI / 180, a2 = 20 * M_PI / 180;
  const cv::Vec3f n1(static_cast<float>(-std::sin(a1)), 0, static_cast<float>(-std::cos(a1)));  // toward the camera
  const cv::Vec3f n2(static_cast<float>(std::sin(a2)), 0, static_cast<float>(-std::cos(a2)));
  NormalMap map;
  map.mask = cv::Mat(camera.height, camera.width, CV_8U, cv::Scalar(255));
  map.normals = cv::Mat(camera.height, camera.width, CV_32FC3);
  for (int y = 0; y < camera.height; ++y)
    for (int x = 0; x < camera.width; ++x) map.normals.at<cv::Vec3f>(y, x) = x % 23 < 8 ? n1 : n2;
  auto tilt_deg = [](const cv::Vec3f& n) { return std::acos(-n[2] / cv::norm(n)) * 180 / M_PI; };
  const double mean_plane =
      tilt_deg(n1 * static_cast<float>(8 / std::cos(a1)) + n2 * static_cast<float>(15 / std::cos(a2)));
  const double pixel_mean = tilt_deg(n1 * 8.0f + n2 * 15.0f);
  ASSERT_NEAR(mean_plane, 20.06, 0.01);
  ASSERT_NEAR(pixel_mean, 5.67, 0.01);
  const NormalMap surface = BlurNormalMap(map, 40, &camera);
  const NormalMap image = BlurNormalMap(map, 40);
  const cv::Vec3f s = surface.normals.at<cv::Vec3f>(30, 200), i = image.normals.at<cv::Vec3f>(30, 200);
  std::printf("measured: surface-weighted tilt %.3f deg (mean plane %.3f), image-weighted %.3f (pixel mean %.3f)\n",
              tilt_deg(s), mean_plane, tilt_deg(i), pixel_mean);
  // Within 0.05 degree: the kernel (sigma 40 px) spans many 23-pixel periods, so what is left is
  // the rays' spread (0.5 degree at most) and float rounding.
  EXPECT_NEAR(tilt_deg(s), mean_plane, 0.05);
  EXPECT_NEAR(tilt_deg(i), pixel_mean, 0.05);
  EXPECT_EQ(cv::countNonZero(surface.mask), camera.width * camera.height);  // the mask is kept

  // The same sawtooth seen 40 degrees off the axis of a wide camera, each pixel's facets tilted
  // about its own ray: the weights must follow the rays, not the optical axis.
  const CameraIntrinsics wide = CameraIntrinsics::FromFieldOfView(1200, 60, 100.0);
  const std::vector<Eigen::Vector3d> rays = wide.PixelRays();
  NormalMap off;
  off.mask = cv::Mat(wide.height, wide.width, CV_8U, cv::Scalar(255));
  off.normals = cv::Mat(wide.height, wide.width, CV_32FC3);
  for (int y = 0; y < wide.height; ++y) {
    for (int x = 0; x < wide.width; ++x) {
      const Eigen::Vector3d d = rays[static_cast<size_t>(y) * wide.width + x].normalized();
      const Eigen::Quaterniond to_ray = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), d);
      const cv::Vec3f& local = x % 23 < 8 ? n1 : n2;
      const Eigen::Vector3d n = to_ray * Eigen::Vector3d(local[0], local[1], local[2]);
      off.normals.at<cv::Vec3f>(y, x) =
          cv::Vec3f(static_cast<float>(n.x()), static_cast<float>(n.y()), static_cast<float>(n.z()));
    }
  }
  const int x40 = static_cast<int>(std::lround(wide.cx + wide.fx * std::tan(40 * M_PI / 180)));
  const Eigen::Vector3d d40 = rays[static_cast<size_t>(30) * wide.width + x40].normalized();
  auto tilt_from_ray_deg = [&](const cv::Vec3f& n) {
    return std::acos(-Eigen::Vector3d(n[0], n[1], n[2]).normalized().dot(d40)) * 180 / M_PI;
  };
  const double off_surface = tilt_from_ray_deg(BlurNormalMap(off, 10, &wide).normals.at<cv::Vec3f>(30, x40));
  // Weights from the optical axis instead (a camera of the same size whose rays all run along z).
  const CameraIntrinsics along_z = CameraIntrinsics::FromFieldOfView(1200, 60, 0.01);
  const double off_axis_weights = tilt_from_ray_deg(BlurNormalMap(off, 10, &along_z).normals.at<cv::Vec3f>(30, x40));
  std::printf("measured: 40 degrees off the axis, tilt from the ray %.3f deg (weights from the optical axis: %.3f)\n",
              off_surface, off_axis_weights);
  // Within 0.5 degree: across the kernel (10 px) the rays turn by about a degree.
  EXPECT_NEAR(off_surface, mean_plane, 0.5);
  EXPECT_GT(std::abs(off_axis_weights - mean_plane), 1.0);
}

// The truth mesh aligned to its own (noisy) maps: what the optimiser itself can do.
TEST(Alignment, RecoversThePoseOfTheTruthMesh) {
  auto scene = Simulate(Scene());
  ASSERT_TRUE(scene.ok()) << scene.status().ToString();
  auto caster = RayCaster::Create(scene->truth);
  ASSERT_TRUE(caster.ok());
  AlignmentOptions options = FromSmallErrors();
  options.map_blur_edges = 0;  // the mesh has all the detail the maps have
  for (const SyntheticView& view : scene->views) {
    const auto result = AlignView(**caster, view.normal_map, view.intrinsics, view.cam_from_world_init, options);
    ASSERT_TRUE(result.ok()) << result.status().ToString();
    const PoseError error = ComparePoses(result->cam_from_world, view.cam_from_world_true, scene->bounding_sphere);
    // From 3 degrees and 0.02 of the size.
    EXPECT_LT(error.rotation_deg, 0.2);
    EXPECT_LT(error.translation_frac, 0.003);
    EXPECT_LT(result->energy, result->initial_energy);
    EXPECT_TRUE(result->usable);
    EXPECT_GT(result->overlap, 0.95);
  }
}

// The energy does not depend on how the mesh is rendered: the full render of every pixel one ray
// at a time (issue 15's start, the reference of `bench align --reference`), the lean render of
// every pixel, bounded, and in packets, at the initial and at the true pose; the lean render counts
// every pixel as a ray without bounds, and fewer with them.
TEST(Alignment, EveryRenderGivesTheSameEnergy) {
  auto scene = Simulate(Scene());
  ASSERT_TRUE(scene.ok()) << scene.status().ToString();
  auto caster = RayCaster::Create(scene->coarse);
  ASSERT_TRUE(caster.ok());
  const SyntheticView& view = scene->views[0];
  const int64_t pixels = static_cast<int64_t>(view.intrinsics.width) * view.intrinsics.height;
  for (const Rigid3d& pose : {view.cam_from_world_init, view.cam_from_world_true}) {
    EnergyRender full;
    full.lean = false;
    const double reference = AlignmentEnergy(**caster, view.normal_map, view.intrinsics, pose, 10.0, full);
    ASSERT_GT(reference, 0.0);
    ASSERT_LT(reference, 0.5);
    for (bool bounded : {false, true}) {
      for (bool packets : {false, true}) {
        EnergyRender lean;
        lean.bounded = bounded;
        lean.packets = packets;
        EnergyStats stats;
        const double e = AlignmentEnergy(**caster, view.normal_map, view.intrinsics, pose, 10.0, lean, &stats);
        const int64_t rays = stats.rays;
        const double overlap = stats.overlap;
        // Packets may report the other face of a shared edge: a rounding of the interpolated normal.
        EXPECT_NEAR(e, reference, 1e-6) << bounded << packets;
        if (!packets) {
          // One ray at a time the spans cast the same rays where the mesh can be: the same
          // energy to the bit, whatever the subsample.
          for (int step : {1, 3}) {
            EnergyRender all = lean, spans = lean;
            all.bounded = false;
            spans.bounded = true;
            all.pixel_step = spans.pixel_step = step;
            EXPECT_EQ(AlignmentEnergy(**caster, view.normal_map, view.intrinsics, pose, 10.0, spans),
                      AlignmentEnergy(**caster, view.normal_map, view.intrinsics, pose, 10.0, all))
                << step;
          }
        }
        EXPECT_GT(overlap, 0.9);
        if (bounded) {
          EXPECT_LT(rays, pixels);
        } else {
          EXPECT_EQ(rays, pixels);
        }
      }
    }
  }
}

// Nelder-Mead stopped once its simplex is 0.002 degree wide (the default) spends fewer evaluations
// than one run until the simplex is 1e-7 wide (0, before issue 15), and loses no accuracy.
TEST(Alignment, StoppingAtASmallSimplexSavesEvaluationsNotAccuracy) {
  auto scene = Simulate(Scene());
  ASSERT_TRUE(scene.ok()) << scene.status().ToString();
  auto caster = RayCaster::Create(scene->truth);
  ASSERT_TRUE(caster.ok());
  AlignmentOptions options = FromSmallErrors();
  options.map_blur_edges = 0;
  for (const SyntheticView& view : scene->views) {
    PoseError error[2];
    int evaluations[2];
    for (int tight : {0, 1}) {
      options.pose_tolerance_deg = tight ? AlignmentOptions().pose_tolerance_deg : 0;
      const auto result = AlignView(**caster, view.normal_map, view.intrinsics, view.cam_from_world_init, options);
      ASSERT_TRUE(result.ok()) << result.status().ToString();
      error[tight] = ComparePoses(result->cam_from_world, view.cam_from_world_true, scene->bounding_sphere);
      evaluations[tight] = result->evaluations;
    }
    std::cout << "measured pose tolerance 0 -> 0.002 deg: " << evaluations[0] << " -> " << evaluations[1]
              << " evaluations, rotation error " << error[0].rotation_deg << " -> " << error[1].rotation_deg
              << " deg, translation " << error[0].translation_frac << " -> " << error[1].translation_frac << "\n";
    EXPECT_LT(evaluations[1], 0.9 * evaluations[0]);  // measured 0.82 and 0.80
    // The two runs take different paths, so nothing bounds their difference but the measurement:
    // 0.0047 against 0.0046 deg, and 5.95e-5 against 5.95e-5 of the size.
    EXPECT_LT(error[1].rotation_deg, error[0].rotation_deg + AlignmentOptions().pose_tolerance_deg);
    EXPECT_LT(error[1].translation_frac, error[0].translation_frac + 1e-5);
    EXPECT_LT(error[1].rotation_deg, 0.02);
  }
}

// A long lens (8-degree field of view) nearly removes perspective, the only cue a normal map gives
// to depth: from an initial pose with the right depth and 3 degrees of rotation error, the depth
// drifts without the prior (measured 0.007 and 0.017 of the size) and stays with it (0.0001).
TEST(Alignment, DepthPriorHoldsTheDepthUnderALongLens) {
  SimulateOptions o = Scene();
  o.fov_x_deg = 8;
  o.init_trans_frac = 0;
  auto scene = Simulate(o);
  ASSERT_TRUE(scene.ok()) << scene.status().ToString();
  auto caster = RayCaster::Create(scene->truth);
  ASSERT_TRUE(caster.ok());
  AlignmentOptions options;
  options.initial_rot_deg = 3.0;
  options.initial_trans_frac = 0.02;
  options.map_blur_edges = 0;
  double worst[2] = {0, 0};
  for (int with_prior = 0; with_prior < 2; ++with_prior) {
    options.depth_prior_weight = with_prior ? 0.01 : 0.0;
    for (const SyntheticView& view : scene->views) {
      const auto result = AlignView(**caster, view.normal_map, view.intrinsics, view.cam_from_world_init, options);
      ASSERT_TRUE(result.ok()) << result.status().ToString();
      const PoseError error = ComparePoses(result->cam_from_world, view.cam_from_world_true, scene->bounding_sphere);
      std::cout << "long lens, depth prior " << options.depth_prior_weight << ": rotation " << error.rotation_deg
                << " deg, translation " << error.translation_frac << " of the size\n";
      worst[with_prior] = std::max(worst[with_prior], error.translation_frac);
      if (with_prior) {
        EXPECT_LT(error.rotation_deg, 0.2);
      }
    }
  }
  EXPECT_LT(worst[1], 0.001);
  EXPECT_LT(worst[1], 0.5 * worst[0]);
}

// The coarse armadillo (the paper's setting): the pose error shrinks to a fraction of the
// initial one. Measured over the two views: see the expectations.
TEST(Alignment, CoarseArmadilloReducesThePoseError) {
  M23_REQUIRE_SHARED_DATA(path, "meshes/armadillo.obj");
  SimulateOptions o = Scene();
  o.scene = path.string();
  o.width = 400;
  o.height = 300;
  auto scene = Simulate(o);
  ASSERT_TRUE(scene.ok());
  auto caster = RayCaster::Create(scene->coarse);
  ASSERT_TRUE(caster.ok());
  AlignmentOptions options = FromSmallErrors();
  for (const SyntheticView& view : scene->views) {
    const auto result = AlignView(**caster, view.normal_map, view.intrinsics, view.cam_from_world_init, options);
    ASSERT_TRUE(result.ok());
    const PoseError error = ComparePoses(result->cam_from_world, view.cam_from_world_true, scene->bounding_sphere);
    std::cout << "coarse armadillo: rotation error " << error.rotation_deg << " deg, translation error "
              << error.translation_frac << " of the size (from 3 deg, 0.02)\n";
    // Measured 0.22 and 0.71 degrees, 0.0018 and 0.0061 of the size with the default low-pass
    // weights (by surface area, for a view aligned alone; by image area before 2026-12-24: 0.56
    // and 0.39 degrees, 0.010 and 0.015): the rotation is well determined; the translation,
    // mostly its depth component, only weakly (issue 15's target is 0.15 degree and 0.003).
    EXPECT_LT(error.rotation_deg, 0.3 * 3.0);
    EXPECT_LT(error.translation_frac, 0.02);
  }
}

// `auto` low-pass weights: by surface area for a view aligned alone (the lean toward its camera
// that the image-weighted low-pass gives pulls it nearer), by image area for views aligned
// jointly (the pull cancels between views around the object). The same poses as naming the
// weights, which give different poses.
TEST(Alignment, AutoWeightsAreSurfaceAloneAndImageJointly) {
  SimulateOptions o = Scene();
  o.map_normals = "face";  // a rough surface, where the two low-passes differ
  o.tied = true;
  auto scene = Simulate(o);
  ASSERT_TRUE(scene.ok());
  auto caster = RayCaster::Create(scene->coarse);
  ASSERT_TRUE(caster.ok());
  std::vector<AlignmentView> views;
  for (const SyntheticView& view : scene->views)
    views.push_back({&view.normal_map, view.intrinsics, view.cam_from_world_init});
  auto align = [&](const std::vector<AlignmentView>& which, const std::string& weights) {
    AlignmentOptions options = FromSmallErrors();
    options.map_blur_weights = weights;
    auto result = AlignRigidly(**caster, which, options);
    EXPECT_TRUE(result.ok()) << result.status().ToString();
    return result.ok() ? result->views[0].cam_from_world : Rigid3d();
  };
  auto apart = [&](const Rigid3d& a, const Rigid3d& b) { return ComparePoses(a, b, scene->bounding_sphere); };
  const std::vector<AlignmentView> alone = {views[0]};
  const PoseError alone_auto_surface = apart(align(alone, "auto"), align(alone, "surface"));
  const PoseError alone_image_surface = apart(align(alone, "image"), align(alone, "surface"));
  const PoseError joint_auto_image = apart(align(views, "auto"), align(views, "image"));
  const PoseError joint_surface_image = apart(align(views, "surface"), align(views, "image"));
  std::cout << "alone: image against surface " << alone_image_surface.rotation_deg
            << " deg; jointly: surface against image " << joint_surface_image.rotation_deg << " deg\n";
  EXPECT_LT(alone_auto_surface.rotation_deg, 1e-9);
  EXPECT_LT(alone_auto_surface.translation_frac, 1e-12);
  EXPECT_LT(joint_auto_image.rotation_deg, 1e-9);
  EXPECT_LT(joint_auto_image.translation_frac, 1e-12);
  EXPECT_GT(alone_image_surface.rotation_deg + 100 * alone_image_surface.translation_frac, 1e-3);
  EXPECT_GT(joint_surface_image.rotation_deg + 100 * joint_surface_image.translation_frac, 1e-3);
}

// Views tied by a rig share one object-pose error: init_v = true_v * M with the same M.
TEST(Alignment, TiedScenesShareOneObjectMotion) {
  SimulateOptions o = Scene();
  o.views = 3;
  o.tied = true;
  auto scene = Simulate(o);
  ASSERT_TRUE(scene.ok());
  const Rigid3d m0 = scene->views[0].cam_from_world_true.Inverse() * scene->views[0].cam_from_world_init;
  const PoseError e0 =
      ComparePoses(scene->views[0].cam_from_world_init, scene->views[0].cam_from_world_true, scene->bounding_sphere);
  EXPECT_NEAR(e0.rotation_deg, 3.0, 1e-6);
  for (const SyntheticView& view : scene->views) {
    const Rigid3d m = view.cam_from_world_true.Inverse() * view.cam_from_world_init;
    EXPECT_LT(RotationDifferenceDeg(m.rotation, m0.rotation), 1e-9);
    EXPECT_LT((m.translation - m0.translation).norm(), 1e-9 * scene->bounding_sphere.radius);
  }
}

// The coarse armadillo from 3 degrees and 0.02 of the size, once view by view and once tied:
// the depth one view can only guess is another view's lateral position. Measured (worst of 3
// views, 320x240): independent 0.29 deg and 0.0051 of the size (surface-weighted low-pass; 0.49
// and 0.018 by image area), tied 0.066 deg and 0.00067.
TEST(Alignment, TiedViewsFixTheDepthOneViewCannot) {
  M23_REQUIRE_SHARED_DATA(path, "meshes/armadillo.obj");
  SimulateOptions o = Scene();
  o.scene = path.string();
  o.views = 3;
  o.width = 320;
  o.height = 240;
  o.tied = true;
  auto scene = Simulate(o);
  ASSERT_TRUE(scene.ok());
  auto caster = RayCaster::Create(scene->coarse);
  ASSERT_TRUE(caster.ok());
  AlignmentOptions options = FromSmallErrors();
  std::vector<AlignmentView> views;
  PoseError independent;
  for (const SyntheticView& view : scene->views) {
    views.push_back({&view.normal_map, view.intrinsics, view.cam_from_world_init});
    const auto one = AlignView(**caster, view.normal_map, view.intrinsics, view.cam_from_world_init, options);
    ASSERT_TRUE(one.ok());
    KeepWorst(ComparePoses(one->cam_from_world, view.cam_from_world_true, scene->bounding_sphere), &independent);
  }
  const auto tied = AlignRigidly(**caster, views, options);
  ASSERT_TRUE(tied.ok()) << tied.status().ToString();
  ASSERT_TRUE(tied->usable) << tied->reason;
  PoseError joint;
  for (size_t v = 0; v < views.size(); ++v) {
    KeepWorst(ComparePoses(tied->views[v].cam_from_world, scene->views[v].cam_from_world_true, scene->bounding_sphere),
              &joint);
    EXPECT_LT(tied->views[v].energy, tied->views[v].initial_energy);
  }
  std::cout << "coarse armadillo, 3 views: independent " << independent.rotation_deg << " deg, "
            << independent.translation_frac << " of the size; tied " << joint.rotation_deg << " deg, "
            << joint.translation_frac << "\n";
  EXPECT_LT(joint.rotation_deg, 0.25);
  EXPECT_LT(joint.translation_frac, 0.002);
  EXPECT_LT(joint.translation_frac, 0.5 * independent.translation_frac);
}

// Started where nothing can improve (the truth mesh against its own noise-free flat maps, compared
// face to face: the energy there is 0), the alignment keeps the start and says so.
TEST(Alignment, KeepsTheStartWhenNothingImproves) {
  SimulateOptions o = Scene();
  o.views = 1;
  o.noise_deg = 0;
  o.map_normals = "face";
  auto scene = Simulate(o);
  ASSERT_TRUE(scene.ok());
  auto caster = RayCaster::Create(scene->truth);
  ASSERT_TRUE(caster.ok());
  AlignmentOptions options;
  options.finest_level = 0;
  options.map_blur_edges = 0;
  options.mesh_normals = "face";
  const SyntheticView& view = scene->views[0];
  const auto result = AlignView(**caster, view.normal_map, view.intrinsics, view.cam_from_world_true, options);
  ASSERT_TRUE(result.ok());
  EXPECT_LT(result->initial_energy, 1e-6);
  EXPECT_FALSE(result->usable);
  EXPECT_NE(result->reason.find("kept the initial pose"), std::string::npos) << result->reason;
  const PoseError e = ComparePoses(result->cam_from_world, view.cam_from_world_true, scene->bounding_sphere);
  EXPECT_EQ(e.rotation_deg, 0);
  EXPECT_EQ(e.translation_frac, 0);
}

// Why the merge's later passes align each view on the other views' maps (`refine_targets`): a mesh
// that carries a view's detail where that view put it, at its wrong pose, holds the view there;
// the other views' maps on the same faces, at their true poses, bring it back. The truth mesh with
// face-shaded maps, view 0 started 1 degree and 0.01 of the size off.
TEST(Alignment, TheOtherViewsMapsCorrectAPoseItsOwnDetailHolds) {
  SimulateOptions o = Scene();
  o.views = 6;
  o.noise_deg = 0;
  o.map_normals = "face";
  o.init_rot_deg = 1.0;
  o.init_trans_frac = 0.01;
  auto scene = Simulate(o);
  ASSERT_TRUE(scene.ok());
  auto caster = RayCaster::Create(scene->truth);
  ASSERT_TRUE(caster.ok());
  std::vector<AlignedView> views = ToAlignedViews(*scene);
  const SyntheticView& view = scene->views[0];
  views[0].cam_from_world = view.cam_from_world_init;  // left out of its own set anyway
  const auto others = OtherViewsFaceNormals(**caster, views, {});
  ASSERT_TRUE(others.ok()) << others.status().ToString();
  // Its own detail where it put it: its map's samples on the faces at the wrong pose.
  const auto own_table = MapNormalsToFaces(**caster, {views[0]}, {});
  ASSERT_TRUE(own_table.ok());
  std::vector<Eigen::Vector3f> own((*caster)->face_normals().size());
  for (size_t f = 0; f < own.size(); ++f)
    own[f] = own_table->Begin(f) == own_table->End(f) ? (*caster)->face_normals()[f].cast<float>()
                                                      : own_table->samples[own_table->Begin(f)].normal.cast<float>();
  AlignmentOptions options;
  options.initial_rot_deg = 1.0;
  options.initial_trans_frac = 0.01;
  options.finest_level = 0;
  options.map_blur_edges = 0;
  options.mesh_normals = "face";
  const PoseError start = ComparePoses(view.cam_from_world_init, view.cam_from_world_true, scene->bounding_sphere);
  const auto held = AlignView(**caster, view.normal_map, view.intrinsics, view.cam_from_world_init, options, &own);
  ASSERT_TRUE(held.ok()) << held.status().ToString();
  const auto freed =
      AlignView(**caster, view.normal_map, view.intrinsics, view.cam_from_world_init, options, &(*others)[0]);
  ASSERT_TRUE(freed.ok()) << freed.status().ToString();
  const PoseError held_error = ComparePoses(held->cam_from_world, view.cam_from_world_true, scene->bounding_sphere);
  const PoseError freed_error = ComparePoses(freed->cam_from_world, view.cam_from_world_true, scene->bounding_sphere);
  std::cout << "start " << start.rotation_deg << " deg, " << start.translation_frac << "; on its own detail "
            << held_error.rotation_deg << " deg, " << held_error.translation_frac << "; on the other views' "
            << freed_error.rotation_deg << " deg, " << freed_error.translation_frac << "\n";
  EXPECT_GT(start.rotation_deg, 0.5);
  EXPECT_GT(held_error.rotation_deg, 0.5 * start.rotation_deg);
  EXPECT_LT(freed_error.rotation_deg, 0.1);
  EXPECT_LT(freed_error.translation_frac, 0.002);
  // Shown normals need the face render, and one per face.
  AlignmentOptions smooth = options;
  smooth.mesh_normals = "smooth";
  EXPECT_EQ(
      AlignView(**caster, view.normal_map, view.intrinsics, view.cam_from_world_init, smooth, &own).status().code(),
      StatusCode::kInvalidInput);
  own.pop_back();
  const auto short_set = AlignView(**caster, view.normal_map, view.intrinsics, view.cam_from_world_init, options, &own);
  EXPECT_NE(short_set.status().message().find("normals shown for"), std::string::npos);
}

TEST(Alignment, BadInputsAreRefused) {
  SimulateOptions o = Scene();
  o.views = 1;
  auto scene = Simulate(o);
  ASSERT_TRUE(scene.ok());
  auto caster = RayCaster::Create(scene->coarse);
  ASSERT_TRUE(caster.ok());
  const SyntheticView& view = scene->views[0];
  // The camera turned 90 degrees away: no overlap at the initial pose.
  const Rigid3d away = Rigid3d(QuaternionFromAxisAngle({0, M_PI / 2, 0}), {0, 0, 0}) * view.cam_from_world_true;
  auto result = AlignView(**caster, view.normal_map, view.intrinsics, away, {});
  EXPECT_EQ(result.status().code(), StatusCode::kInvalidInput);
  EXPECT_NE(result.status().message().find("give a better initial pose"), std::string::npos);
  NormalMap empty = view.normal_map;
  empty.mask.setTo(0);
  result = AlignView(**caster, empty, view.intrinsics, view.cam_from_world_init, {});
  EXPECT_EQ(result.status().message(), "alignment: the normal map has no valid pixel");
  result = AlignView(**caster, view.normal_map, view.intrinsics.Scaled(0.5), view.cam_from_world_init, {});
  EXPECT_NE(result.status().message().find("the normal map is 240x180 but the camera is 120x90"), std::string::npos);
}

}  // namespace
}  // namespace m23
