#include "reconstruct/enhancement.h"

#include <ceres/gradient_checker.h>
#include <gtest/gtest.h>

#include <iostream>
#include <random>

#include "core/mesh_smoothing.h"
#include "core/shapes.h"
#include "reconstruct/enhancement_costs.h"
#include "reconstruct/evaluation.h"

namespace m23 {
namespace {

// Each cost functor's automatic derivatives against numeric ones at random points.
void ExpectDerivativesMatch(ceres::CostFunction* cost, int blocks) {
  std::unique_ptr<ceres::CostFunction> owned(cost);
  std::mt19937 rng(9);
  std::normal_distribution<double> g;
  for (int trial = 0; trial < 10; ++trial) {
    std::vector<std::vector<double>> values(blocks, std::vector<double>(3));
    for (auto& v : values)
      for (double& x : v) x = g(rng);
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

TEST(Enhancement, BadInputs) {
  const Mesh sphere = MakeSphere(2);
  EXPECT_EQ(EnhanceGeometry(sphere, {Eigen::Vector3d::UnitZ()}, {}).status().code(), StatusCode::kInvalidInput);
  EXPECT_EQ(EnhanceGeometry(sphere, sphere.normals, {.position_weight = 0}).status().message(),
            "position_weight: must be > 0");
}

}  // namespace
}  // namespace m23
