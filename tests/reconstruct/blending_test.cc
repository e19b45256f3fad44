#include "reconstruct/blending.h"

#include <gtest/gtest.h>

#include <iostream>
#include <opencv2/imgproc.hpp>

#include "core/shapes.h"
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
  o.map_normals = "smooth";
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

// Mean |N_i - N_j| / |x_i - x_j| over edges crossing the border of the overlap, and inside it,
// where the biased view sees the sphere head-on (the crop line, not its fading silhouette).
void GradientsAtAndInsideBorder(const Mesh& mesh, const BlendResult& blend, const Rigid3d& cam_from_world,
                                double* border, double* inside) {
  const Eigen::Vector3d center = cam_from_world.Inverse().translation.normalized();
  double sum_border = 0, sum_inside = 0;
  int n_border = 0, n_inside = 0;
  for (const auto& [i, j] : UniqueEdges(mesh)) {
    if (mesh.vertices[i].dot(center) < 0.4 || mesh.vertices[j].dot(center) < 0.4) continue;
    const int a = blend.views_per_vertex[i], b = blend.views_per_vertex[j];
    const double g = (blend.normals[i] - blend.normals[j]).norm() / (mesh.vertices[i] - mesh.vertices[j]).norm();
    if ((a == 1 && b == 2) || (a == 2 && b == 1)) {
      sum_border += g;
      ++n_border;
    } else if (a == 2 && b == 2) {
      sum_inside += g;
      ++n_inside;
    }
  }
  ASSERT_GT(n_border, 20);
  ASSERT_GT(n_inside, 100);
  *border = sum_border / n_border;
  *inside = sum_inside / n_inside;
}

// Mean jump, in degrees, of the error field (blended minus true normal) across border edges.
double ErrorJumpAtBorderDeg(const Mesh& mesh, const BlendResult& blend, const Rigid3d& cam_from_world) {
  const Eigen::Vector3d center = cam_from_world.Inverse().translation.normalized();
  double sum = 0;
  int n = 0;
  for (const auto& [i, j] : UniqueEdges(mesh)) {
    if (mesh.vertices[i].dot(center) < 0.4 || mesh.vertices[j].dot(center) < 0.4) continue;
    const int a = blend.views_per_vertex[i], b = blend.views_per_vertex[j];
    if (!((a == 1 && b == 2) || (a == 2 && b == 1))) continue;
    // On the unit sphere the true normal is the position.
    sum += ((blend.normals[i] - mesh.vertices[i]) - (blend.normals[j] - mesh.vertices[j])).norm() * 180 / M_PI;
    ++n;
  }
  return n ? sum / n : 0;
}

TEST(Blending, BiasedMapLeavesNoSeam) {
  TwoViews t = MakeTwoViews();
  const auto blend = BlendNormals(*t.caster, t.views, {});
  ASSERT_TRUE(blend.ok()) << blend.status().ToString();
  double border = 0, inside = 0;
  GradientsAtAndInsideBorder(t.caster->mesh(), *blend, t.views[1].cam_from_world, &border, &inside);
  // A unit sphere's normal field has gradient 1 everywhere; a seam would raise it at the border.
  EXPECT_LT(border, 1.1 * inside) << "border " << border << " inside " << inside;

  // Without the gradient term the same inputs do leave a seam: the test can tell.
  BlendingOptions no_edges;
  no_edges.edge_weight = 0;
  no_edges.border_px = 0;
  const auto seam = BlendNormals(*t.caster, t.views, no_edges);
  ASSERT_TRUE(seam.ok());
  double seam_border = 0, seam_inside = 0;
  GradientsAtAndInsideBorder(t.caster->mesh(), *seam, t.views[1].cam_from_world, &seam_border, &seam_inside);
  EXPECT_GT(seam_border, seam_border > 0 ? seam_inside : 1.0);
  // The error field jumps across the border without the gradient term (by about a third of the
  // 3-degree bias); the gradient term spreads the bias over the overlap instead (measured: 0.25
  // against 1.04 degrees at edge_weight 3).
  const double jump = ErrorJumpAtBorderDeg(t.caster->mesh(), *blend, t.views[1].cam_from_world);
  const double seam_jump = ErrorJumpAtBorderDeg(t.caster->mesh(), *seam, t.views[1].cam_from_world);
  std::cout << "error jump at the overlap border: " << jump << " deg with the gradient term, " << seam_jump
            << " deg without\n";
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

TEST(Blending, MismatchedSizesAreRefused) {
  TwoViews t = MakeTwoViews();
  t.views[0].intrinsics = t.views[0].intrinsics.Scaled(0.5);
  EXPECT_EQ(BlendNormals(*t.caster, t.views, {}).status().code(), StatusCode::kInvalidInput);
}

}  // namespace
}  // namespace m23
