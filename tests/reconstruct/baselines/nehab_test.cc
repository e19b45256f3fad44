#include "reconstruct/baselines/nehab.h"

#include <gtest/gtest.h>

#include <iostream>
#include <random>

#include "core/shapes.h"
#include "reconstruct/evaluation.h"

namespace m23 {
namespace {

// The unit sphere with seeded radial noise (1% of the radius), and the exact sphere normals.
Mesh NoisySphere(double amplitude) {
  Mesh mesh = MakeSphere(4);
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0, amplitude);
  for (auto& v : mesh.vertices) v *= 1 + g(rng);
  ComputeVertexNormals(&mesh);
  return mesh;
}

std::vector<Eigen::Vector3d> ExactNormals(const Mesh& mesh) {
  std::vector<Eigen::Vector3d> n;
  for (const auto& v : mesh.vertices) n.push_back(v.normalized());
  return n;
}

// With exact normals and a small lambda the normals decide the shape and the positions fix its
// scale: the noise goes. lambda = 0.1 in the unsquared form is about 0.012 in the squared one.
// Smaller still, the opposite-edge constraint's bias shrinks the sphere (measured: mean radius
// 0.99 at lambda 0.01, 0.52 at 0.001; docs/baselines.md).
TEST(IteratedNehab, ExactNormalsAndSmallLambdaRecoverTheSphere) {
  const Mesh truth = MakeSphere(4);
  const Mesh noisy = NoisySphere(0.01);
  for (double sigma : {0.0, 4.0}) {
    const auto result = IteratedNehab(noisy, ExactNormals(noisy), {},
                                      {.lambda = 0.1, .iterations = 3, .correction_sigma_edges = sigma});
    ASSERT_TRUE(result.ok()) << result.status().ToString();
    const auto before = EvaluateMesh(noisy, truth, {.samples = 20000});
    const auto after = EvaluateMesh(result->mesh, truth, {.samples = 20000});
    ASSERT_TRUE(before.ok() && after.ok());
    std::cout << "correction sigma " << sigma << ": rms " << before->rms_over_radius << " -> " << after->rms_over_radius
              << ", normals " << before->normal_mean_deg << " -> " << after->normal_mean_deg << " deg\n";
    // Measured 0.0070 -> 0.0007 (the level-4 icosphere's own chord error is about 6e-4) and
    // 13.1 -> 0.1 degrees.
    EXPECT_LT(after->rms_over_radius, 0.15 * before->rms_over_radius);
    EXPECT_LT(after->normal_mean_deg, 0.05 * before->normal_mean_deg);
  }
}

// A large lambda keeps the input.
TEST(IteratedNehab, LargeLambdaKeepsThePositions) {
  const Mesh noisy = NoisySphere(0.01);
  const auto result = IteratedNehab(noisy, ExactNormals(noisy), {}, {.lambda = 0.999, .iterations = 1});
  ASSERT_TRUE(result.ok());
  double worst = 0;
  for (size_t i = 0; i < noisy.vertices.size(); ++i)
    worst = std::max(worst, (result->mesh.vertices[i] - noisy.vertices[i]).norm());
  EXPECT_LT(worst, 1e-4);
}

TEST(IteratedNehab, DiffusionOfAConstantFieldIsTheIdentity) {
  const Mesh sphere = MakeSphere(2);
  const auto out = DiffuseVertexField(
      VertexNeighbors(sphere), std::vector<Eigen::Vector3d>(sphere.vertices.size(), Eigen::Vector3d(1, 2, 3)), 10);
  for (const auto& v : out) EXPECT_LT((v - Eigen::Vector3d(1, 2, 3)).norm(), 1e-12);
  EXPECT_EQ(DiffusionStepsForSigma(4.0), 37);
}

TEST(IteratedNehab, RejectsBadOptions) {
  const Mesh sphere = MakeSphere(2);
  EXPECT_EQ(IteratedNehab(sphere, sphere.normals, {}, {.lambda = 0}).status().message(), "lambda: must be in (0, 1)");
  EXPECT_EQ(IteratedNehab(sphere, sphere.normals, {}, {.weighting = "cubed"}).status().message(),
            "weighting: must be unsquared or squared, got 'cubed'");
  EXPECT_EQ(IteratedNehab(sphere, sphere.normals, {0.5}, {}).status().code(), StatusCode::kInvalidInput);
}

}  // namespace
}  // namespace m23
