#include "reconstruct/evaluation.h"

#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include "core/shapes.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {

TEST(Evaluation, IdenticalMeshesHaveNoError) {
  const Mesh sphere = MakeSphere(4);
  const auto result = EvaluateMesh(sphere, sphere, {});
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  EXPECT_LT(result->rms_over_radius, 1e-6);  // float32 closest points
  EXPECT_LT(result->normal_mean_deg, 1e-3);
}

// The calibration: a sphere scaled by 1.001 is 0.001 of the radius off everywhere.
TEST(Evaluation, ScaledSphereGivesKnownDistance) {
  const Mesh truth = MakeSphere(6);
  Mesh scaled = truth;
  for (auto& v : scaled.vertices) v *= 1.001;
  const auto result = EvaluateMesh(scaled, truth, {});
  ASSERT_TRUE(result.ok());
  EXPECT_NEAR(result->radius, 1.0, 1e-9);
  EXPECT_NEAR(result->rms_over_radius, 0.001, 0.001 * 0.02);
  EXPECT_NEAR(result->mean_over_radius, 0.001, 0.001 * 0.02);
  EXPECT_NEAR(result->hausdorff_over_radius, 0.001, 0.001 * 0.02);
  EXPECT_LT(result->normal_mean_deg, 0.01);  // same directions
}

TEST(Evaluation, ShiftedCubeGivesKnownNumbers) {
  // A cube of side 2 moved by 0.01 along x: the two x faces are 0.01 off, the other four are
  // exactly on the truth except for a 0.01 strip: mean distance about 0.01 * 2/6.
  const Mesh truth = MakeCube(8);
  Mesh moved = truth;
  for (auto& v : moved.vertices) v.x() += 0.01;
  const auto result = EvaluateMesh(moved, truth, {});
  ASSERT_TRUE(result.ok());
  const double radius = std::sqrt(3.0);
  EXPECT_NEAR(result->mean_over_radius * radius, 0.01 / 3, 0.01 / 3 * 0.05);
  EXPECT_NEAR(result->hausdorff_over_radius * radius, 0.01, 1e-5);
  EXPECT_NEAR(result->p95_over_radius * radius, 0.01, 1e-5);
}

// The split `bench paper` reports: a sphere whose half that no map saw is 0.002 of the radius too
// large. The error is all in the unseen half, and the seen half has none.
TEST(Evaluation, SplitErrorBySeenPutsTheErrorWhereTheMapsDidNotLook) {
  const Mesh truth = MakeSphere(5);
  std::vector<int> views_per_face(truth.faces.size());
  for (size_t f = 0; f < truth.faces.size(); ++f) {
    const auto& face = truth.faces[f];
    const double x = truth.vertices[face[0]].x() + truth.vertices[face[1]].x() + truth.vertices[face[2]].x();
    views_per_face[f] = x > 0 ? 2 : 0;
  }
  Mesh result = truth;
  for (auto& v : result.vertices)
    if (v.x() < 0) v *= 1.002;
  const auto seen = SeenTruthVertices(truth, truth, views_per_face);
  ASSERT_TRUE(seen.ok()) << seen.status().ToString();
  const auto split = SplitErrorBySeen(result, truth, *seen);
  ASSERT_TRUE(split.ok()) << split.status().ToString();
  // The unseen half is off by 0.002 but for the seam's vertices, which sit on the seen side too.
  EXPECT_NEAR(split->unseen_rms_over_radius, 0.002, 0.002 * 0.05);
  EXPECT_LT(split->seen_rms_over_radius, 1e-4);
  EXPECT_NEAR(split->unseen_vertex_fraction, 0.5, 0.03);
  EXPECT_GT(split->unseen_share_of_squares, 0.98);

  // Everything seen: one part, and it carries the error.
  const auto every_vertex = SeenTruthVertices(truth, truth, std::vector<int>(truth.faces.size(), 1));
  ASSERT_TRUE(every_vertex.ok());
  const auto all_seen = SplitErrorBySeen(result, truth, *every_vertex);
  ASSERT_TRUE(all_seen.ok());
  EXPECT_EQ(all_seen->unseen_vertex_fraction, 0.0);
  EXPECT_NEAR(all_seen->seen_rms_over_radius, 0.002 / std::sqrt(2.0), 0.002 * 0.05);

  const auto wrong = SeenTruthVertices(truth, truth, std::vector<int>(3, 1));
  ASSERT_FALSE(wrong.ok());
  EXPECT_NE(wrong.status().message().find("3 view counts for"), std::string::npos) << wrong.status().ToString();
  const auto wrong_labels = SplitErrorBySeen(result, truth, std::vector<bool>(3, true));
  ASSERT_FALSE(wrong_labels.ok());
  EXPECT_NE(wrong_labels.status().message().find("3 labels for"), std::string::npos)
      << wrong_labels.status().ToString();
}

TEST(Evaluation, HeatmapIsWritten) {
  const auto dir = testing::MakeTempDir("heatmap");
  const Mesh sphere = MakeSphere(3);
  std::vector<double> errors(sphere.vertices.size());
  for (size_t i = 0; i < errors.size(); ++i) errors[i] = sphere.vertices[i].x() > 0 ? 0.002 : 0.0;
  ASSERT_TRUE(WriteErrorHeatmap(dir / "h.png", sphere, errors, 0.001, 200, 200).ok());
  const cv::Mat image = cv::imread((dir / "h.png").string());
  ASSERT_EQ(image.cols, 200);
  // Right half (x > 0 seen from +z) saturates red, left half is blue (BGR).
  const cv::Vec3b right = image.at<cv::Vec3b>(100, 130), left = image.at<cv::Vec3b>(100, 70);
  EXPECT_GT(right[2], 2 * right[0]);
  EXPECT_GT(left[0], 2 * left[2]);
  EXPECT_EQ(image.at<cv::Vec3b>(2, 2), cv::Vec3b(255, 255, 255));
  EXPECT_EQ(WriteErrorHeatmap(dir / "x.png", sphere, {1.0}, 0.001).code(), StatusCode::kInvalidInput);
}

}  // namespace
}  // namespace m23
