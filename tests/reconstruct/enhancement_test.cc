#include "reconstruct/enhancement.h"

#include <ceres/gradient_checker.h>
#include <gtest/gtest.h>

#include <functional>
#include <iostream>
#include <random>

#include "core/mesh_smoothing.h"
#include "core/shapes.h"
#include "reconstruct/enhancement_costs.h"
#include "reconstruct/evaluation.h"

namespace m23 {
namespace {

using Points = std::vector<std::vector<double>>;

// Each cost functor's automatic derivatives against numeric ones at ten points drawn by `draw`
// (default: every coordinate standard normal).
void ExpectDerivativesMatch(ceres::CostFunction* cost, int blocks,
                            std::function<Points(std::mt19937&)> draw = nullptr) {
  std::unique_ptr<ceres::CostFunction> owned(cost);
  std::mt19937 rng(9);
  std::normal_distribution<double> g;
  for (int trial = 0; trial < 10; ++trial) {
    Points values(blocks, std::vector<double>(3));
    if (draw) {
      values = draw(rng);
    } else {
      for (auto& v : values)
        for (double& x : v) x = g(rng);
    }
    std::vector<const double*> parameters;
    for (auto& v : values) parameters.push_back(v.data());
    ceres::NumericDiffOptions numeric;
    const std::vector<const ceres::Manifold*>* no_manifolds = nullptr;
    ceres::GradientChecker checker(owned.get(), no_manifolds, numeric);
    ceres::GradientChecker::ProbeResults results;
    EXPECT_TRUE(checker.Probe(parameters.data(), 1e-6, &results)) << results.error_log;
    EXPECT_LT(results.maximum_relative_error, 1e-6);
  }
}

TEST(EnhancementCosts, AutomaticDerivativesMatchNumeric) {
  ExpectDerivativesMatch(costs::PositionCost::Create({0.1, -0.2, 0.3}, 0.5, 0.7), 1);
  ExpectDerivativesMatch(costs::FaceNormalCost::Create(Eigen::Vector3d(1, 2, -2).normalized(), 2.0), 3);
  ExpectDerivativesMatch(costs::EdgeOrthogonalityCost::Create(Eigen::Vector3d(0, 0.6, 0.8), 1.5, 0.3), 2);
}

// The vertex-normal cost on fans of five faces (a mesh's one-ring, randomly perturbed: random
// points everywhere would make faces with angles near 180 degrees, where a numeric derivative
// itself is off).
TEST(EnhancementCosts, VertexNormalDerivativesMatchNumeric) {
  ExpectDerivativesMatch(
      costs::VertexNormalCost::Create(Eigen::Vector3d(0, 0.6, 0.8), 1.5, {{1, 2}, {2, 3}, {3, 4}, {4, 5}, {5, 1}}, 6),
      6, [](std::mt19937& rng) {
        std::normal_distribution<double> g(0, 0.15);
        Points values = {{g(rng), g(rng), g(rng)}};
        for (int k = 0; k < 5; ++k) {
          const double a = 2 * M_PI * k / 5;
          values.push_back({std::cos(a) + g(rng), std::sin(a) + g(rng), g(rng)});
        }
        return values;
      });
}

// The vertex-normal residual vanishes exactly where ComputeVertexNormals gives the target.
TEST(EnhancementCosts, VertexNormalResidualMatchesComputeVertexNormals) {
  Mesh mesh = MakeBumpy(2);
  ComputeVertexNormals(&mesh);
  const int v = 0;
  std::vector<std::pair<int, int>> incident;
  for (const auto& f : mesh.faces)
    for (int k = 0; k < 3; ++k)
      if (f[k] == v) incident.emplace_back(f[(k + 1) % 3], f[(k + 2) % 3]);
  const costs::VertexFan fan = costs::MakeVertexFan(v, incident);
  const auto& faces = fan.faces;
  ASSERT_GE(faces.size(), 5u);
  std::vector<const double*> parameters;
  for (int u : fan.vertices) parameters.push_back(mesh.vertices[u].data());
  double r[3];
  const costs::VertexNormalCost exact(mesh.normals[v], 1.0, faces);
  ASSERT_TRUE(exact(parameters.data(), r));
  EXPECT_NEAR(std::abs(r[0]) + std::abs(r[1]) + std::abs(r[2]), 0.0, 1e-12);
  const costs::VertexNormalCost other(Eigen::Vector3d(mesh.normals[v] + Eigen::Vector3d(0.1, 0, 0)).normalized(), 1.0,
                                      faces);
  ASSERT_TRUE(other(parameters.data(), r));
  EXPECT_GT(std::abs(r[0]) + std::abs(r[1]) + std::abs(r[2]), 0.05);
}

TEST(EnhancementCosts, FaceNormalResidualIsZeroForTheRightNormal) {
  const costs::FaceNormalCost cost(Eigen::Vector3d(0, 0, 1), 1.0);
  const double a[3] = {0, 0, 0}, b[3] = {1, 0, 0}, c[3] = {0, 1, 0};
  double r[3];
  ASSERT_TRUE(cost(a, b, c, r));
  EXPECT_NEAR(std::abs(r[0]) + std::abs(r[1]) + std::abs(r[2]), 0.0, 1e-15);
  ASSERT_TRUE(cost(a, c, b, r));  // flipped face: the residual is -2 along z
  EXPECT_NEAR(r[2], -2.0, 1e-15);
}

// With the true normals of the relief as targets, the coarse bumpy shell gets its relief back.
TEST(Enhancement, ExactNormalsRestoreRelief) {
  Mesh truth = MakeBumpy(5);
  Mesh coarse = truth;
  ASSERT_TRUE(SmoothMesh({.sigma = 4 * MeanEdgeLength(truth)}, &coarse).ok());
  const auto before = EvaluateMesh(coarse, truth, {.samples = 50000});
  ASSERT_TRUE(before.ok());
  const auto enhanced = EnhanceGeometry(coarse, truth.normals, {});
  ASSERT_TRUE(enhanced.ok()) << enhanced.status().ToString();
  EXPECT_TRUE(enhanced->usable) << enhanced->report;
  const auto after = EvaluateMesh(enhanced->mesh, truth, {.samples = 50000});
  ASSERT_TRUE(after.ok());
  std::cout << "exact normals: rms " << before->rms_over_radius << " -> " << after->rms_over_radius
            << " of the radius, normals " << before->normal_mean_deg << " -> " << after->normal_mean_deg << " deg\n";
  // Measured: normals to 0.51 of the coarse error; rms below 0.6 (see the printed line).
  EXPECT_LT(after->rms_over_radius, 0.6 * before->rms_over_radius);
  EXPECT_LT(after->normal_mean_deg, 0.6 * before->normal_mean_deg);
}

// The vertex-normal term added to the face term: with exact targets the relief comes back further
// than with the face term alone (the maps show interpolated vertex normals, which the face term,
// matching their corner mean, smooths once more).
TEST(Enhancement, VertexTermSharpensTheRelief) {
  Mesh truth = MakeBumpy(5);
  Mesh coarse = truth;
  ASSERT_TRUE(SmoothMesh({.sigma = 4 * MeanEdgeLength(truth)}, &coarse).ok());
  const auto face_only = EnhanceGeometry(coarse, truth.normals, {});
  const auto with_vertex = EnhanceGeometry(coarse, truth.normals, {.vertex_weight = 1.0});
  ASSERT_TRUE(face_only.ok() && with_vertex.ok());
  const auto a = EvaluateMesh(face_only->mesh, truth, {.samples = 50000});
  const auto b = EvaluateMesh(with_vertex->mesh, truth, {.samples = 50000});
  ASSERT_TRUE(a.ok() && b.ok());
  std::cout << "face term: rms " << a->rms_over_radius << ", normals " << a->normal_mean_deg
            << " deg; with the vertex term: rms " << b->rms_over_radius << ", normals " << b->normal_mean_deg
            << " deg\n";
  EXPECT_LT(b->rms_over_radius, a->rms_over_radius);
  EXPECT_LT(b->normal_mean_deg, a->normal_mean_deg);
}

TEST(Enhancement, BadInputs) {
  const Mesh sphere = MakeSphere(2);
  EXPECT_EQ(EnhanceGeometry(sphere, {Eigen::Vector3d::UnitZ()}, {}).status().code(), StatusCode::kInvalidInput);
  EXPECT_EQ(EnhanceGeometry(sphere, sphere.normals, {.position_weight = 0}).status().message(),
            "position_weight: must be > 0");
  EXPECT_EQ(EnhanceGeometry(sphere, sphere.normals, {.vertex_weight = -1}).status().message(),
            "vertex_weight: must be >= 0");
}

}  // namespace
}  // namespace m23
