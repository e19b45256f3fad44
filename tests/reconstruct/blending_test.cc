#include "reconstruct/blending.h"

#include <gtest/gtest.h>

#include <iostream>
#include <opencv2/imgproc.hpp>

#include "core/shapes.h"
#include "reconstruct/merge.h"
#include "reconstruct/synthetic.h"

namespace m23 {
namespace {

// Two overlapping views of a sphere with true poses; the second map is biased by 3 degrees.
struct TwoViews {
  std::unique_ptr<RayCaster> caster;
  std::vector<AlignedView> views;
};

TwoViews MakeTwoViews() {
  SimulateOptions o;
  o.scene = "sphere";
  o.level = 5;
  o.views = 4;  // 90 degrees apart: views 0 and 1 overlap by about half
  o.width = 320;
  o.height = 240;
  o.noise_deg = 0;
  o.map_normals = "face";  // the blend then meets the face normals exactly where unbiased
  auto scene = Simulate(o);
  EXPECT_TRUE(scene.ok());
  TwoViews out;
  out.caster = std::move(RayCaster::Create(scene->truth)).value();
  const Eigen::Matrix3d bias =
      QuaternionFromAxisAngle(Eigen::Vector3d(1, 0, 0) * (3.0 * M_PI / 180)).toRotationMatrix();
  for (int v = 0; v < 2; ++v) {
    const SyntheticView& s = scene->views[v];
    AlignedView view{s.normal_map.normals.clone(), s.normal_map.mask.clone()};
    view.map = {s.normal_map.normals.clone(), s.normal_map.mask.clone()};
    view.intrinsics = s.intrinsics;
    view.cam_from_world = s.cam_from_world_true;
    if (v == 1) {
      // Biased, and cropped to a disc around the point both views see best (half way between
      // them), so that its border lies where both see the sphere well (at a silhouette the
      // cosine weights fade anyway, which hides a seam).
      const Eigen::Vector3d c0 = scene->views[0].cam_from_world_true.Inverse().translation.normalized();
      const Eigen::Vector3d c1 = s.cam_from_world_true.Inverse().translation.normalized();
      const Eigen::Vector2d p = s.intrinsics.Project(s.cam_from_world_true * (c0 + c1).normalized());
      cv::Mat disc(view.map.mask.size(), CV_8U, cv::Scalar(0));
      cv::circle(disc, cv::Point(static_cast<int>(p.x()), static_cast<int>(p.y())), view.map.mask.rows / 6,
                 cv::Scalar(255), cv::FILLED);
      view.map.mask &= disc;
      for (int y = 0; y < view.map.normals.rows; ++y)
        for (int x = 0; x < view.map.normals.cols; ++x) {
          cv::Vec3f& n = view.map.normals.at<cv::Vec3f>(y, x);
          const Eigen::Vector3d b = bias * Eigen::Vector3d(n[0], n[1], n[2]);
          n = cv::Vec3f(b.x(), b.y(), b.z());
        }
    }
    out.views.push_back(view);
  }
  return out;
}

// Adjacent faces facing the biased view, on the border of the overlap (one seen by one view, the
// other by two) and inside it (both seen by two).
struct BorderPairs {
  std::vector<std::pair<int, int>> border, inside;
};

BorderPairs FacePairs(const Mesh& mesh, const BlendResult& blend, const Rigid3d& cam_from_world) {
  const Eigen::Vector3d center = cam_from_world.Inverse().translation.normalized();
  BorderPairs pairs;
  for (const auto& [f, g] : AdjacentFacePairs(mesh)) {
    const auto& a = mesh.faces[f];
    const auto& b = mesh.faces[g];
    if ((mesh.vertices[a[0]] + mesh.vertices[a[1]] + mesh.vertices[a[2]]).normalized().dot(center) < 0.4) continue;
    if ((mesh.vertices[b[0]] + mesh.vertices[b[1]] + mesh.vertices[b[2]]).normalized().dot(center) < 0.4) continue;
    const int va = blend.views_per_face[f], vb = blend.views_per_face[g];
    if ((va == 1 && vb == 2) || (va == 2 && vb == 1)) pairs.border.emplace_back(f, g);
    if (va == 2 && vb == 2) pairs.inside.emplace_back(f, g);
  }
  return pairs;
}

// Mean jump, in degrees, of the error field (blended minus true face normal) across `pairs`.
double ErrorJumpDeg(const Mesh& mesh, const BlendResult& blend, const std::vector<std::pair<int, int>>& pairs) {
  const std::vector<Eigen::Vector3d> truth = FaceNormals(mesh);
  double sum = 0;
  for (const auto& [f, g] : pairs)
    sum += ((blend.face_normals[f] - truth[f]) - (blend.face_normals[g] - truth[g])).norm() * 180 / M_PI;
  return pairs.empty() ? 0 : sum / static_cast<double>(pairs.size());
}

TEST(Blending, BiasedMapLeavesNoSeam) {
  TwoViews t = MakeTwoViews();
  const auto blend = BlendNormals(*t.caster, t.views, {});
  ASSERT_TRUE(blend.ok()) << blend.status().ToString();
  const Mesh& mesh = t.caster->mesh();
  const BorderPairs pairs = FacePairs(mesh, *blend, t.views[1].cam_from_world);
  ASSERT_GT(pairs.border.size(), 40u);
  ASSERT_GT(pairs.inside.size(), 200u);
  // Without the gradient term the same inputs do leave a seam: the test can tell.
  BlendingOptions no_edges;
  no_edges.edge_weight = 0;
  no_edges.border_px = 0;
  const auto seam = BlendNormals(*t.caster, t.views, no_edges);
  ASSERT_TRUE(seam.ok());
  const BorderPairs seam_pairs = FacePairs(mesh, *seam, t.views[1].cam_from_world);
  ASSERT_GT(seam_pairs.border.size(), 40u);
  // The error field jumps across the border without the gradient term (measured 0.63 degree of
  // the 3-degree bias); the gradient term spreads the bias over the overlap instead (0.19,
  // against 0.07 between neighbours inside the overlap).
  const double jump = ErrorJumpDeg(mesh, *blend, pairs.border);
  const double seam_jump = ErrorJumpDeg(mesh, *seam, seam_pairs.border);
  const double inside = ErrorJumpDeg(mesh, *blend, pairs.inside);
  std::cout << "error jump at the overlap border: " << jump << " deg with the gradient term, " << seam_jump
            << " deg without; " << inside << " deg between faces inside the overlap\n";
  EXPECT_GT(seam_jump, 0.5) << "without the edge term";
  EXPECT_LT(jump, 0.4 * seam_jump) << "with the edge term: " << jump << " vs " << seam_jump;
}

TEST(Blending, UnbiasedMapsReproduceTheTrueNormals) {
  TwoViews t = MakeTwoViews();
  t.views.resize(1);
  const auto blend = BlendNormals(*t.caster, t.views, {});
  ASSERT_TRUE(blend.ok());
  double sum_deg = 0;
  int seen = 0;
  for (size_t i = 0; i < blend->normals.size(); ++i) {
    if (blend->views_per_vertex[i] == 0) continue;
    sum_deg += AngleBetweenDeg(blend->normals[i], t.caster->mesh().vertices[i]);
    ++seen;
  }
  EXPECT_LT(sum_deg / seen, 0.2);  // interpolation of the rendered maps only
  EXPECT_GT(blend->seen_vertices, 1000);
}

// A face turned more than 90 degrees from the fold prior, where no view sees it, falls back on the
// prior's normal; where a view sees it, the maps decide. The prior here is the mesh's own normals
// reversed on the faces no view sees, so every one of those counts as folded.
TEST(Blending, UnseenFoldedFacesFallBackOnTheFoldPrior) {
  TwoViews t = MakeTwoViews();
  t.views.resize(1);
  const Mesh& mesh = t.caster->mesh();
  const std::vector<Eigen::Vector3d> own = FaceNormals(mesh);
  const auto plain = BlendNormals(*t.caster, t.views, {});
  ASSERT_TRUE(plain.ok());
  std::vector<Eigen::Vector3d> prior = own;
  int unseen = 0;
  for (size_t f = 0; f < own.size(); ++f) {
    if (plain->views_per_face[f] > 0) continue;
    prior[f] = -own[f];
    ++unseen;
  }
  ASSERT_GT(unseen, 1000);
  const auto blend = BlendNormals(*t.caster, t.views, {}, &prior);
  ASSERT_TRUE(blend.ok()) << blend.status().ToString();
  double unseen_deg = 0, seen_deg = 0, plain_unseen_deg = 0;
  int seen = 0;
  for (size_t f = 0; f < own.size(); ++f) {
    if (plain->views_per_face[f] > 0) {
      seen_deg += AngleBetweenDeg(blend->face_normals[f], plain->face_normals[f]);
      ++seen;
    } else {
      unseen_deg += AngleBetweenDeg(blend->face_normals[f], prior[f]);
      plain_unseen_deg += AngleBetweenDeg(plain->face_normals[f], prior[f]);
    }
  }
  std::cout << "unseen faces: " << unseen_deg / unseen << " deg from the prior (" << plain_unseen_deg / unseen
            << " without it); seen faces moved " << seen_deg / seen << " deg\n";
  EXPECT_LT(unseen_deg / unseen, 5.0);
  EXPECT_GT(plain_unseen_deg / unseen, 170.0);
  EXPECT_LT(seen_deg / seen, 1.0);
  const std::vector<Eigen::Vector3d> short_prior(own.size() - 1, Eigen::Vector3d::UnitZ());
  const auto wrong = BlendNormals(*t.caster, t.views, {}, &short_prior);
  EXPECT_EQ(wrong.status().code(), StatusCode::kInvalidInput);
}

// Maps drawn with the mesh's own face normals, at true poses, blend back to exactly those
// normals: a face's target is the mean of the pixels it covers.
// Three views of the bumpy shell, face-shaded maps without noise: each face's samples are its own
// normal exactly.
SimulateOptions FlatBumpyScene() {
  SimulateOptions o;
  o.scene = "bumpy";
  o.level = 4;
  o.views = 3;
  o.width = 320;
  o.height = 240;
  o.noise_deg = 0;
  o.map_normals = "face";
  return o;
}

TEST(Blending, FlatMapsOfTheMeshGiveItsFaceNormals) {
  auto scene = Simulate(FlatBumpyScene());
  ASSERT_TRUE(scene.ok());
  auto caster = RayCaster::Create(scene->truth);
  ASSERT_TRUE(caster.ok());
  const std::vector<AlignedView> views = ToAlignedViews(*scene);
  const auto blend = BlendNormals(**caster, views, {});
  ASSERT_TRUE(blend.ok()) << blend.status().ToString();
  const std::vector<Eigen::Vector3d> truth = FaceNormals(scene->truth);
  double worst = 0;
  for (size_t f = 0; f < truth.size(); ++f)
    if (blend->views_per_face[f] > 0) worst = std::max(worst, AngleBetweenDeg(blend->face_normals[f], truth[f]));
  EXPECT_LT(worst, 0.01);
  EXPECT_GT(blend->seen_faces, static_cast<int>(truth.size()) / 2);
  // Solved by conjugate gradients (no fallback to the factorisation, which reports -1). The maps
  // are the mesh's own normals, where the solve starts, so it may stop at once (0 iterations at 1e-8).
  EXPECT_GE(blend->solver_iterations, 0);
  EXPECT_LT(blend->solver_iterations, 200);
  // Unseen faces keep the mesh's own normal; vertex normals are the angle-weighted mean.
  const std::vector<Eigen::Vector3d> vertex = VertexNormalsFromFaceNormals(scene->truth, blend->face_normals);
  for (size_t i = 0; i < vertex.size(); i += 97) EXPECT_LT(AngleBetweenDeg(vertex[i], blend->normals[i]), 1e-9);
}

// Pixels near a depth discontinuity of the render are left out: there the map may show another
// part of the object. On a sphere every face is seen away from discontinuities except at the rim.
TEST(Blending, OcclusionMarginLeavesOutPixelsAtTheSilhouette) {
  TwoViews t = MakeTwoViews();
  t.views.resize(1);
  BlendingOptions none;
  none.occlusion_margin_px = 0;
  BlendingOptions wide;
  wide.occlusion_margin_px = 6;
  const auto all = CollectFacePixels(*t.caster, t.views[0], none);
  const auto kept = CollectFacePixels(*t.caster, t.views[0], wide);
  ASSERT_TRUE(all.ok() && kept.ok());
  const size_t n_all = all->pixel.size(), n_kept = kept->pixel.size();
  EXPECT_LT(n_kept, n_all);
  // The disc's rim of 6 pixels out of a radius of about 100: about an eighth of the pixels.
  const double lost = 1.0 - static_cast<double>(n_kept) / n_all;
  EXPECT_GT(lost, 0.05);
  EXPECT_LT(lost, 0.25);
  // No kept pixel lies within 6 pixels of the silhouette.
  const RenderedView render = t.caster->Render(t.views[0].intrinsics, t.views[0].cam_from_world);
  cv::Mat outside = render.mask == 0, distance;
  cv::distanceTransform(~outside, distance, cv::DIST_L2, 3);
  float nearest = 1e9;
  for (const auto& p : kept->pixel) nearest = std::min(nearest, distance.at<float>(cvRound(p.y()), cvRound(p.x())));
  EXPECT_GT(nearest, 6.0f);
}

// A face's cosine is computed where the face has pixels, and is then the cosine between the view
// ray to its centroid and its normal; a face without pixels has NaN, which no `>=` test passes.
TEST(Blending, FaceCosinesWhereTheFacesHavePixels) {
  TwoViews t = MakeTwoViews();
  const auto pixels = CollectFacePixels(*t.caster, t.views[0], BlendingOptions{});
  ASSERT_TRUE(pixels.ok());
  const Mesh& mesh = t.caster->mesh();
  const std::vector<Eigen::Vector3d> normals = FaceNormals(mesh);
  size_t with = 0, without = 0;
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    if (pixels->offsets[f + 1] == pixels->offsets[f]) {
      ++without;
      EXPECT_TRUE(std::isnan(pixels->face_cosine[f])) << f;
      continue;
    }
    ++with;
    const auto& face = mesh.faces[f];
    const Eigen::Vector3d centroid = (mesh.vertices[face[0]] + mesh.vertices[face[1]] + mesh.vertices[face[2]]) / 3;
    const Eigen::Vector3d in_camera = t.views[0].cam_from_world * centroid;
    const double expected = -in_camera.normalized().dot(t.views[0].cam_from_world.RotationMatrix() * normals[f]);
    EXPECT_NEAR(pixels->face_cosine[f], expected, 1e-6) << f;
  }
  EXPECT_GT(with, mesh.faces.size() / 4);  // a sphere: about half its faces face the camera
  EXPECT_GT(without, mesh.faces.size() / 4);
}

// The merge pipeline starts each blend from the one before: from a solution, the conjugate
// gradients meet the same normals in fewer iterations. A start of the wrong size is refused.
TEST(Blending, AStartFromTheLastBlendMeetsTheSameNormalsSooner) {
  TwoViews t = MakeTwoViews();
  const auto plain = BlendNormals(*t.caster, t.views, {});
  ASSERT_TRUE(plain.ok());
  const auto again = BlendNormals(*t.caster, t.views, {}, nullptr, &plain->face_normals);
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  double worst = 0;
  for (size_t f = 0; f < plain->face_normals.size(); ++f)
    worst = std::max(worst, AngleBetweenDeg(plain->face_normals[f], again->face_normals[f]));
  std::cout << "from the own normals " << plain->solver_iterations << " iterations, from the last blend "
            << again->solver_iterations << "; worst difference " << worst << " deg\n";
  EXPECT_LT(worst, 0.01);
  EXPECT_GT(plain->solver_iterations, 0);
  EXPECT_GE(again->solver_iterations, 0);  // the solve, not the factorisation fallback (-1)
  EXPECT_LT(again->solver_iterations, plain->solver_iterations);
  const std::vector<Eigen::Vector3d> short_start(plain->face_normals.size() - 1, Eigen::Vector3d::UnitZ());
  const auto wrong = BlendNormals(*t.caster, t.views, {}, nullptr, &short_start);
  EXPECT_EQ(wrong.status().code(), StatusCode::kInvalidInput);
  EXPECT_NE(wrong.status().message().find("initial normals"), std::string::npos) << wrong.status().message();
}

// The merge's steps keep the blend's topology (its face pairs and its system's sparsity): a blend
// with a kept topology gives what one without gives, to the bit, and a topology made for other
// faces is made again.
TEST(Blending, AKeptTopologyGivesTheSameBlend) {
  TwoViews t = MakeTwoViews();
  const auto plain = BlendNormals(*t.caster, t.views, {});
  ASSERT_TRUE(plain.ok());
  BlendingTopology topology;
  for (int round = 0; round < 2; ++round) {  // made, then kept
    const auto kept = BlendNormals(*t.caster, t.views, {}, nullptr, nullptr, &topology);
    ASSERT_TRUE(kept.ok()) << kept.status().ToString();
    EXPECT_EQ(kept->face_normals, plain->face_normals) << round;
    EXPECT_EQ(kept->solver_iterations, plain->solver_iterations);
    EXPECT_EQ(topology.faces, t.caster->mesh().faces);
  }
  // A topology of another mesh (a coarser sphere) is not used as it is.
  auto other = RayCaster::Create(MakeSphere(3));
  ASSERT_TRUE(other.ok());
  BlendingTopology stale;
  ASSERT_TRUE(BlendNormals(**other, t.views, {}, nullptr, nullptr, &stale).ok());
  const auto remade = BlendNormals(*t.caster, t.views, {}, nullptr, nullptr, &stale);
  ASSERT_TRUE(remade.ok()) << remade.status().ToString();
  EXPECT_EQ(remade->face_normals, plain->face_normals);
}

// Each view's "other views' normals" are the others' maps on the faces, never its own: with view 1's
// map turned by 3 degrees, view 1's own set shows the truth wherever another view sees a face, the
// others' sets show its turn where view 1 alone of the others sees a face, and a face no other
// view sees keeps the mesh's own normal.
TEST(Blending, OtherViewsFaceNormalsLeaveEachViewOut) {
  auto scene = Simulate(FlatBumpyScene());
  ASSERT_TRUE(scene.ok());
  auto caster = RayCaster::Create(scene->truth);
  ASSERT_TRUE(caster.ok());
  std::vector<AlignedView> views = ToAlignedViews(*scene);
  const Eigen::Matrix3f turn =
      QuaternionFromAxisAngle(Eigen::Vector3d(1, 0, 0) * (3.0 * M_PI / 180)).toRotationMatrix().cast<float>();
  for (int y = 0; y < views[1].map.normals.rows; ++y)
    for (int x = 0; x < views[1].map.normals.cols; ++x) {
      cv::Vec3f& n = views[1].map.normals.at<cv::Vec3f>(y, x);
      const Eigen::Vector3f m = turn * Eigen::Vector3f(n[0], n[1], n[2]);
      n = cv::Vec3f(m.x(), m.y(), m.z());
    }
  const auto shown = OtherViewsFaceNormals(**caster, views, {});
  ASSERT_TRUE(shown.ok()) << shown.status().ToString();
  ASSERT_EQ(shown->size(), 3u);
  const auto table = MapNormalsToFaces(**caster, views, {});
  ASSERT_TRUE(table.ok());
  const std::vector<Eigen::Vector3d> truth = FaceNormals(scene->truth);
  // View 1's turn in the mesh frame.
  const Eigen::Matrix3d cam1 = views[1].cam_from_world.RotationMatrix();
  const Eigen::Matrix3d turned_in_world = cam1.transpose() * turn.cast<double>() * cam1;
  double own_worst = 0, truth_worst = 0, turned_worst = 0, turned_from_truth = 0;
  int own_faces = 0, truth_faces = 0, turned_faces = 0;
  for (size_t f = 0; f < truth.size(); ++f) {
    bool seen[3] = {false, false, false};
    for (size_t i = table->Begin(f); i < table->End(f); ++i) seen[table->samples[i].view] = true;
    for (int v = 0; v < 3; ++v) {
      const Eigen::Vector3d n = (*shown)[v][f].cast<double>();
      const bool by_others = (seen[0] && v != 0) || (seen[1] && v != 1) || (seen[2] && v != 2);
      if (!by_others) {  // the mesh's own normal
        own_worst = std::max(own_worst, AngleBetweenDeg(n, truth[f]));
        ++own_faces;
      } else if (v == 1 || !seen[1]) {  // only unturned maps among the others
        truth_worst = std::max(truth_worst, AngleBetweenDeg(n, truth[f]));
        ++truth_faces;
      } else if (!seen[v == 0 ? 2 : 0]) {  // the turned map alone among the others
        turned_worst = std::max(turned_worst, AngleBetweenDeg(n, turned_in_world * truth[f]));
        turned_from_truth = std::max(turned_from_truth, AngleBetweenDeg(n, truth[f]));
        ++turned_faces;
      }
    }
  }
  EXPECT_GT(own_faces, 100);
  EXPECT_GT(truth_faces, 1000);
  EXPECT_GT(turned_faces, 100);
  EXPECT_LT(own_worst, 1e-5);
  EXPECT_LT(truth_worst, 0.01);  // face-shaded maps without noise: the faces' own normals
  EXPECT_LT(turned_worst, 0.01);
  EXPECT_GT(turned_from_truth, 2.0);  // the turn is there to be seen
  std::vector<AlignedView> mismatched = views;
  mismatched[2].intrinsics = mismatched[2].intrinsics.Scaled(0.5);
  EXPECT_EQ(OtherViewsFaceNormals(**caster, mismatched, {}).status().code(), StatusCode::kInvalidInput);
}

TEST(Blending, MismatchedSizesAreRefused) {
  TwoViews t = MakeTwoViews();
  t.views[0].intrinsics = t.views[0].intrinsics.Scaled(0.5);
  EXPECT_EQ(BlendNormals(*t.caster, t.views, {}).status().code(), StatusCode::kInvalidInput);
}

}  // namespace
}  // namespace m23
