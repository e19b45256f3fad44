#include <gtest/gtest.h>

#include <random>

#include "core/mesh_io.h"
#include "core/mesh_smoothing.h"
#include "core/shapes.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {

double MeanRadius(const Mesh& mesh) {
  double sum = 0;
  for (const auto& v : mesh.vertices) sum += v.norm();
  return sum / static_cast<double>(mesh.vertices.size());
}

TEST(Smoothing, CorrectedFilterRemovesNoiseWithoutShrinking) {
  // Radial noise on a sphere: both filters remove it (the smoothed noisy sphere is close to the
  // smoothed clean one); only the plain filter shrinks the sphere.
  const Mesh clean = MakeSphere(5);
  Mesh noisy = clean;
  double noise2 = 0;
  std::mt19937 rng(4);
  std::normal_distribution<double> gauss(0.0, 0.01);
  for (size_t i = 0; i < noisy.vertices.size(); ++i) {
    const double e = gauss(rng);  // white: independent per vertex
    noisy.vertices[i] *= 1 + e;
    noise2 += e * e;
  }
  const double noise_rms = std::sqrt(noise2 / static_cast<double>(noisy.vertices.size()));
  const double sigma = 4 * MeanEdgeLength(clean);
  for (bool corrected : {true, false}) {
    Mesh a = noisy, b = clean;
    ASSERT_TRUE(SmoothMesh({.sigma = sigma, .second_laplacian = corrected}, &a).ok());
    ASSERT_TRUE(SmoothMesh({.sigma = sigma, .second_laplacian = corrected}, &b).ok());
    // Radial residual: the shape's error (vertices also slide along the surface, harmlessly).
    double residual2 = 0;
    for (size_t i = 0; i < a.vertices.size(); ++i) {
      residual2 += std::pow(a.vertices[i].norm() - b.vertices[i].norm(), 2);
    }
    // trimesh2's one-ring correction moves each vertex a further third of the way toward its
    // ring, so a third of a vertex's own offset stays whatever sigma (measured 0.35 of the noise's
    // RMS for sigma from 1 to 8 edge lengths): white noise drops below 0.4 of its RMS.
    EXPECT_LT(std::sqrt(residual2 / static_cast<double>(a.vertices.size())), 0.4 * noise_rms) << corrected;
    EXPECT_EQ(a.faces, noisy.faces);
  }
  Mesh corrected = clean, plain = clean;
  ASSERT_TRUE(SmoothMesh({.sigma = sigma, .second_laplacian = true}, &corrected).ok());
  ASSERT_TRUE(SmoothMesh({.sigma = sigma, .second_laplacian = false}, &plain).ok());
  const double plain_shrink = 1 - MeanRadius(plain), corrected_shrink = 1 - MeanRadius(corrected);
  EXPECT_GT(plain_shrink, 0.001);
  EXPECT_LT(std::abs(corrected_shrink), 0.3 * plain_shrink);
}

TEST(Smoothing, RejectsBadSigma) {
  Mesh m = MakeSphere(1);
  EXPECT_EQ(SmoothMesh({.sigma = 0}, &m).message(), "sigma: must be a positive width in mesh units, got 0.000000");
}

// The paper's protocol on the real armadillo: measured here at 0.0040 of the bounding radius
// (RMS vertex displacement; `merge23d eval` gives the surface figure) with the corrected filter.
TEST(Smoothing, CoarseArmadilloIsPlausibleAndKeepsTopology) {
  M23_REQUIRE_SHARED_DATA(path, "meshes/armadillo.obj");
  auto truth = ReadMesh(path);
  ASSERT_TRUE(truth.ok());
  Mesh coarse = *truth;
  ASSERT_TRUE(SmoothMesh({.sigma = 4 * MeanEdgeLength(*truth)}, &coarse).ok());
  EXPECT_EQ(coarse.faces, truth->faces);
  EXPECT_EQ(CountBoundaryEdges(coarse), 0);
  const double radius = BoundingSphere(truth->vertices).radius;
  double sum2 = 0;
  for (size_t i = 0; i < coarse.vertices.size(); ++i) sum2 += (coarse.vertices[i] - truth->vertices[i]).squaredNorm();
  const double rms = std::sqrt(sum2 / static_cast<double>(coarse.vertices.size())) / radius;
  EXPECT_GT(rms, 0.002);
  EXPECT_LT(rms, 0.008);
  // Not shrunk: the bounding radius changes by under 1%.
  EXPECT_NEAR(BoundingSphere(coarse.vertices).radius / radius, 1.0, 0.01);
}

}  // namespace
}  // namespace m23
