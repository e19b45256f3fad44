#include "reconstruct/baselines/poisson.h"

#include <gtest/gtest.h>

#include <iostream>

#include "core/shapes.h"
#include "reconstruct/evaluation.h"

namespace m23 {
namespace {

// A closed sphere with its exact normals: every pass stays closed (nothing lies outside the data,
// so nothing is trimmed) and on the sphere.
TEST(IteratedPoisson, SphereStaysClosedAndNearTheTruth) {
  const Mesh truth = MakeSphere(4);
  const auto result = IteratedPoisson(truth, truth.normals, {.iterations = 2});
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  EXPECT_EQ(result->boundary_edges, 0);
  for (int trimmed : result->trimmed_vertices) EXPECT_EQ(trimmed, 0);
  EXPECT_EQ(result->target_normals.size(), result->mesh.vertices.size());
  const auto error = EvaluateMesh(result->mesh, truth, {.samples = 20000});
  ASSERT_TRUE(error.ok());
  std::cout << "poisson on the sphere: depth " << result->depths[0] << ", rms " << error->rms_over_radius
            << " of the radius, normals " << error->normal_mean_deg << " deg\n";
  // Tolerance: a tenth of the mean edge length (0.03 of the radius at level 4).
  EXPECT_LT(error->rms_over_radius, 0.003);
  EXPECT_LT(error->normal_mean_deg, 2.0);
}

TEST(IteratedPoisson, TransferredNormalsMatchTheSource) {
  const Mesh fine = MakeSphere(4), coarse = MakeSphere(2);
  const auto normals = TransferVertexNormals(coarse, coarse.normals, fine);
  ASSERT_TRUE(normals.ok());
  double worst = 0;
  for (size_t i = 0; i < fine.vertices.size(); ++i) worst = std::max(worst, 1 - (*normals)[i].dot(fine.normals[i]));
  EXPECT_LT(worst, 1e-3);  // interpolated normals of a level-2 sphere: within 2.5 degrees
}

TEST(IteratedPoisson, RejectsBadOptions) {
  const Mesh sphere = MakeSphere(2);
  EXPECT_EQ(IteratedPoisson(sphere, sphere.normals, {.iterations = 0}).status().message(),
            "iterations: must be at least 1");
  EXPECT_EQ(IteratedPoisson(sphere, sphere.normals, {.trim_edges = 0}).status().message(),
            "trim_edges: must be > 0 mean edge lengths");
  EXPECT_EQ(IteratedPoisson(sphere, {}, {}).status().code(), StatusCode::kInvalidInput);
}

}  // namespace
}  // namespace m23
