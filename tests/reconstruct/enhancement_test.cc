#include "reconstruct/enhancement.h"

#include <ceres/gradient_checker.h>
#include <gtest/gtest.h>

#include <iostream>
#include <random>
#include <thread>

#include "core/mesh_smoothing.h"
#include "core/shapes.h"
#include "reconstruct/evaluation.h"
#include "reconstruct/internal/enhancement_costs.h"

namespace m23 {
namespace {

// A cost functor's automatic derivatives against numeric ones at ten random points.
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
  ExpectDerivativesMatch(costs::FaceEdgesCost::Create(Eigen::Vector3d(0, 0.6, 0.8), 1.5, 0.3), 3);
  ExpectDerivativesMatch(costs::AnchorCost::Create({0.1, -0.2, 0.3}, {0.4, 0.1, -0.3},
                                                   Eigen::Vector3d(1, 2, -2).normalized(), 0.5, 2.0, 0.7),
                         1);
  ExpectDerivativesMatch(costs::OrientationCost::Create(Eigen::Vector3d(0, 0.6, 0.8), 0.7, 1.5), 3);
}

// The direct solver differentiates the functors on the stack (costs::Linearize, ceres::Jet);
// Ceres' solvers through AutoDiffCostFunction. Both must give the same residuals and Jacobians,
// to the bit (the same Jets, the same arithmetic), at random points.
template <typename Cost>
void ExpectLinearizeIsAutoDiff(const Cost& cost) {
  const std::unique_ptr<ceres::CostFunction> reference(costs::AutoDiff(cost));
  constexpr int kRows = Cost::kResiduals, kCorners = Cost::kCorners;
  std::mt19937 rng(11);
  std::normal_distribution<double> g;
  for (int trial = 0; trial < 10; ++trial) {
    double corners[kCorners][3];
    const double* at[kCorners];
    for (int k = 0; k < kCorners; ++k) {
      for (double& x : corners[k]) x = g(rng);
      at[k] = corners[k];
    }
    double residuals[kRows], jacobian[kRows * 3 * kCorners], plain[kRows];
    ASSERT_TRUE(costs::Linearize(cost, at, residuals, jacobian));
    ASSERT_TRUE(costs::Residuals(cost, at, plain));
    double expected[kRows], blocks[kCorners][kRows * 3];
    double* jacobians[kCorners];
    for (int k = 0; k < kCorners; ++k) jacobians[k] = blocks[k];
    ASSERT_TRUE(reference->Evaluate(at, expected, jacobians));
    for (int i = 0; i < kRows; ++i) {
      EXPECT_EQ(residuals[i], expected[i]) << i;
      EXPECT_EQ(plain[i], expected[i]) << i;
      for (int k = 0; k < kCorners; ++k)
        for (int c = 0; c < 3; ++c)
          EXPECT_EQ(jacobian[i * 3 * kCorners + 3 * k + c], blocks[k][i * 3 + c]) << i << " " << k << " " << c;
    }
  }
}

TEST(EnhancementCosts, StackDerivativesAreAutoDiffCostFunctions) {
  ExpectLinearizeIsAutoDiff(costs::FaceEdgesCost(Eigen::Vector3d(0, 0.6, 0.8), 1.5, 0.3));
  ExpectLinearizeIsAutoDiff(costs::OrientationCost(Eigen::Vector3d(0, 0.6, 0.8), 0.7, 1.5));
  ExpectLinearizeIsAutoDiff(
      costs::AnchorCost({0.1, -0.2, 0.3}, {0.4, 0.1, -0.3}, Eigen::Vector3d(1, 2, -2).normalized(), 0.5, 2.0, 0.7));
}

TEST(EnhancementCosts, OrientationTellsAFaceFromItsMirrorImage) {
  const costs::OrientationCost cost(Eigen::Vector3d(0, 0, 1), 0.5, 4.0);  // area 0.5, factor 2
  const double a[3] = {0, 0, 0}, b[3] = {1, 0, 0}, c[3] = {0, 1, 0};
  double r[3];
  ASSERT_TRUE(cost(a, b, c, r));
  EXPECT_NEAR(std::abs(r[0]) + std::abs(r[1]) + std::abs(r[2]), 0.0, 1e-15);
  ASSERT_TRUE(cost(a, c, b, r));  // the mirror image: the same edges, the vector area reversed
  EXPECT_NEAR(r[2], -4.0, 1e-15);
  const costs::FaceEdgesCost edges(Eigen::Vector3d(0, 0, 1), 1.0, 1.0);
  ASSERT_TRUE(edges(a, c, b, r));  // which the edges' residuals do not see
  EXPECT_NEAR(std::abs(r[0]) + std::abs(r[1]) + std::abs(r[2]), 0.0, 1e-15);
}

TEST(EnhancementCosts, FaceEdgesVanishWhereTheFaceHasTheTargetNormal) {
  const costs::FaceEdgesCost cost(Eigen::Vector3d(0, 0, 1), 4.0, 2.0);  // factor sqrt(4) / 2 = 1
  const double a[3] = {0, 0, 0}, b[3] = {1, 0, 0}, c[3] = {0, 1, 0};
  double r[3];
  ASSERT_TRUE(cost(a, b, c, r));
  EXPECT_NEAR(std::abs(r[0]) + std::abs(r[1]) + std::abs(r[2]), 0.0, 1e-15);
  const double lifted[3] = {0, 1, 0.5};  // the third corner lifted: edges b->c and c->a tilt
  ASSERT_TRUE(cost(a, b, lifted, r));
  EXPECT_NEAR(r[0], 0.0, 1e-15);
  EXPECT_NEAR(r[1], 0.5, 1e-15);
  EXPECT_NEAR(r[2], -0.5, 1e-15);
}

TEST(EnhancementCosts, AnchorSplitsPositionAndTangentialPulls) {
  const Eigen::Vector3d n(0, 0, 1);
  const costs::AnchorCost cost({0, 0, 0}, {1, 0, 0}, n, 1.0, 4.0, 1.0);
  const double x[3] = {1, 2, 3};  // from xk: 2 along y (tangential), 3 along the normal
  double r[6];
  ASSERT_TRUE(cost(x, r));
  EXPECT_NEAR(r[0], 1, 1e-15);  // position: x - x0
  EXPECT_NEAR(r[1], 2, 1e-15);
  EXPECT_NEAR(r[2], 3, 1e-15);
  EXPECT_NEAR(r[3], 0, 1e-15);  // tangential: 2 (I - n n^T)(x - xk) = (0, 4, 0)
  EXPECT_NEAR(r[4], 4, 1e-15);
  EXPECT_NEAR(r[5], 0, 1e-15);
}

TEST(EnhancementCosts, LineManifoldMovesAlongItsDirection) {
  const Eigen::Vector3d d = Eigen::Vector3d(1, -2, 2).normalized();
  const costs::LineManifold line(d);
  const double x[3] = {0.5, 0.25, -1};
  const double delta[1] = {0.3};
  double y[3], back[1], jacobian[3];
  ASSERT_TRUE(line.Plus(x, delta, y));
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(y[k], x[k] + 0.3 * d[k], 1e-15);
  ASSERT_TRUE(line.Minus(y, x, back));
  EXPECT_NEAR(back[0], 0.3, 1e-15);
  ASSERT_TRUE(line.PlusJacobian(x, jacobian));
  for (int k = 0; k < 3; ++k) EXPECT_EQ(jacobian[k], d[k]);
}

// The low band of a displacement goes, the high band stays (the 3D field: `anchor_field = vector`).
TEST(Enhancement, HighPassRemovesTheLowBandOfTheDisplacement) {
  const Mesh sphere = MakeSphere(4);
  // A wavelength of 20 mean edge lengths (the unit sphere's diameter is 2).
  auto filter = DisplacementHighPass::Create(sphere, 20 * MeanEdgeLength(sphere) / 2, "vector");
  ASSERT_TRUE(filter.ok()) << filter.status().ToString();
  // A translation is the lowest band there is: it goes entirely.
  std::vector<Eigen::Vector3d> moved = sphere.vertices;
  for (auto& v : moved) v += Eigen::Vector3d(0.1, -0.2, 0.05);
  ASSERT_TRUE(filter->Apply(sphere.vertices, &moved).ok());
  double residual = 0;
  for (size_t i = 0; i < moved.size(); ++i) residual = std::max(residual, (moved[i] - sphere.vertices[i]).norm());
  EXPECT_LT(residual, 1e-9);
  // Vertex-to-vertex alternation (the highest band) mostly stays: the filter damps a mode of
  // eigenvalue lambda by 1 / (1 + t lambda), t = 20^2 / (1.5 (2 pi)^2) = 6.8 here.
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0, 0.001);
  std::vector<Eigen::Vector3d> noisy = sphere.vertices, kept = sphere.vertices;
  double before = 0, after = 0;
  for (size_t i = 0; i < noisy.size(); ++i) noisy[i] += Eigen::Vector3d(g(rng), g(rng), g(rng));
  kept = noisy;
  ASSERT_TRUE(filter->Apply(sphere.vertices, &kept).ok());
  for (size_t i = 0; i < noisy.size(); ++i) {
    before += (noisy[i] - sphere.vertices[i]).squaredNorm();
    after += (kept[i] - sphere.vertices[i]).squaredNorm();
  }
  EXPECT_GT(after, 0.8 * before) << "white noise is mostly high band";
  auto off = DisplacementHighPass::Create(sphere, 0);
  ASSERT_TRUE(off.ok());
  std::vector<Eigen::Vector3d> same = moved;
  ASSERT_TRUE(off->Apply(sphere.vertices, &same).ok());
  EXPECT_EQ(same, moved);
}

// Along the normals (the default field): an offset of the whole surface in or out (a limb's
// thickness, which no normal sees) is the lowest band and goes entirely; a short bump along the
// normals mostly stays; motion within the tangent planes is not touched.
TEST(Enhancement, HighPassAlongTheNormalsRemovesAUniformOffset) {
  const Mesh sphere = MakeSphere(4);
  auto filter = DisplacementHighPass::Create(sphere, 20 * MeanEdgeLength(sphere) / 2, "normal");
  ASSERT_TRUE(filter.ok()) << filter.status().ToString();
  Mesh anchor = sphere;
  anchor.normals.clear();
  ComputeVertexNormals(&anchor);
  const std::vector<Eigen::Vector3d>& n = anchor.normals;

  std::vector<Eigen::Vector3d> shrunk = sphere.vertices;
  for (size_t i = 0; i < shrunk.size(); ++i) shrunk[i] -= 0.05 * n[i];
  ASSERT_TRUE(filter->Apply(sphere.vertices, &shrunk).ok());
  double residual = 0;
  for (size_t i = 0; i < shrunk.size(); ++i) residual = std::max(residual, (shrunk[i] - sphere.vertices[i]).norm());
  EXPECT_LT(residual, 1e-9) << "a uniform offset along the normals is the lowest band";

  // White noise along the normals (vertex to vertex: the highest band) mostly stays.
  std::mt19937 rng(5);
  std::normal_distribution<double> g(0, 0.001);
  std::vector<Eigen::Vector3d> bumps = sphere.vertices;
  for (size_t i = 0; i < bumps.size(); ++i) bumps[i] += g(rng) * n[i];
  std::vector<Eigen::Vector3d> kept = bumps;
  ASSERT_TRUE(filter->Apply(sphere.vertices, &kept).ok());
  double before = 0, after = 0;
  for (size_t i = 0; i < bumps.size(); ++i) {
    before += (bumps[i] - sphere.vertices[i]).squaredNorm();
    after += (kept[i] - sphere.vertices[i]).squaredNorm();
  }
  EXPECT_GT(after, 0.8 * before);
  EXPECT_LT(after, before);

  // A rotation about z moves the vertices within their tangent planes (to rounding of the vertex
  // normals against the radial direction): nothing of it goes.
  std::vector<Eigen::Vector3d> turned = sphere.vertices;
  for (auto& v : turned) v += 0.01 * Eigen::Vector3d(-v.y(), v.x(), 0);
  std::vector<Eigen::Vector3d> after_turn = turned;
  ASSERT_TRUE(filter->Apply(sphere.vertices, &after_turn).ok());
  double moved = 0;
  for (size_t i = 0; i < turned.size(); ++i) moved = std::max(moved, (after_turn[i] - turned[i]).norm());
  EXPECT_LT(moved, 1e-3 * 0.01);

  // The filter factorises on a thread of its own after Create returns; moved at once (while that
  // thread may still run) it filters as one that was used where it was made, to the bit.
  auto again = DisplacementHighPass::Create(sphere, 20 * MeanEdgeLength(sphere) / 2, "normal");
  ASSERT_TRUE(again.ok());
  DisplacementHighPass moved_filter = std::move(*again);
  std::vector<Eigen::Vector3d> kept_again = bumps;
  ASSERT_TRUE(moved_filter.Apply(sphere.vertices, &kept_again).ok());
  EXPECT_EQ(kept_again, kept);
  // One dropped before its factorisation is read waits for it and goes.
  EXPECT_TRUE(DisplacementHighPass::Create(sphere, 20 * MeanEdgeLength(sphere) / 2, "normal").ok());

  auto wrong = DisplacementHighPass::Create(sphere, 0.1, "radial");
  ASSERT_FALSE(wrong.ok());
  EXPECT_NE(wrong.status().message().find("anchor_field"), std::string::npos) << wrong.status().ToString();
}

// With the truth's exact face normals as fixed targets (the coarse bumpy shell shares the truth's
// faces, so the truth is reachable), the relief comes back: the optimiser converges to what the
// normals say.
TEST(Enhancement, ExactFaceNormalsRestoreRelief) {
  const Mesh truth = MakeBumpy(5);
  Mesh coarse = truth;
  ASSERT_TRUE(SmoothMesh({.sigma = 4 * MeanEdgeLength(truth)}, &coarse).ok());
  const auto before = EvaluateMesh(coarse, truth, {.samples = 50000});
  ASSERT_TRUE(before.ok());
  EnhancementOptions calibration;
  calibration.iterations = 12;
  calibration.position_weight = 1e-5;
  calibration.tangential_weight = 0;
  calibration.anchor_wavelength_frac = 0;
  const auto enhanced = EnhanceGeometry(coarse, {FaceNormals(truth), {}}, calibration);
  ASSERT_TRUE(enhanced.ok()) << enhanced.status().ToString();
  EXPECT_TRUE(enhanced->usable);
  ASSERT_EQ(enhanced->steps.size(), 12u);
  EXPECT_NEAR(enhanced->steps.back().position_weight, 1e-5, 1e-12);
  const auto after = EvaluateMesh(enhanced->mesh, truth, {.samples = 50000});
  ASSERT_TRUE(after.ok());
  std::cout << "exact face normals: rms " << before->rms_over_radius << " -> " << after->rms_over_radius
            << " of the radius, normals " << before->normal_mean_deg << " -> " << after->normal_mean_deg << " deg\n";
  EXPECT_LT(after->rms_over_radius, 0.2 * before->rms_over_radius);
  EXPECT_LT(after->normal_mean_deg, 0.2 * before->normal_mean_deg);
}

// A vertex slid across its one-ring folds faces over within the surface: their edges still lie
// in the tangent plane, so the normal term is content, and the position term holds the fold where
// the input has it. The orientation term unfolds them.
TEST(Enhancement, OrientationTermUnfoldsAFoldedFace) {
  const Mesh sphere = MakeSphere(4);
  const std::vector<Eigen::Vector3d> targets = FaceNormals(sphere);
  const double edge = MeanEdgeLength(sphere);
  Mesh folded = sphere;
  const int v = 7;
  const Eigen::Vector3d n = folded.vertices[v].normalized();
  const Eigen::Vector3d slide = n.unitOrthogonal() * 1.5 * edge;
  folded.vertices[v] = (folded.vertices[v] + slide).normalized() * folded.vertices[v].norm();
  const auto count_folded = [&](const Mesh& mesh) {
    const std::vector<Eigen::Vector3d> normals = FaceNormals(mesh);
    int count = 0;
    for (size_t f = 0; f < normals.size(); ++f) count += normals[f].dot(targets[f]) < 0;
    return count;
  };
  const int before = count_folded(folded);
  ASSERT_GE(before, 1);
  const auto folded_after = [&](double weight) {
    EnhancementOptions o;
    o.orientation_weight = weight;
    o.anchor_wavelength_frac = 0;
    const auto r = EnhanceGeometry(folded, {targets, {}}, o);
    EXPECT_TRUE(r.ok()) << r.status().ToString();
    return r.ok() ? count_folded(r->mesh) : -1;
  };
  const int without = folded_after(0), with = folded_after(0.1);
  std::cout << "folded faces: " << before << " before, " << without
            << " after five steps without the orientation term, " << with << " with it\n";
  EXPECT_GE(without, 1);  // a fold stays
  EXPECT_EQ(with, 0);
}

// The tangential term holds vertices where they are along the surface; without it they slide.
TEST(Enhancement, TangentialTermKeepsVerticesFromSliding) {
  const Mesh truth = MakeBumpy(4);
  Mesh coarse = truth;
  ASSERT_TRUE(SmoothMesh({.sigma = 4 * MeanEdgeLength(truth)}, &coarse).ok());
  ComputeVertexNormals(&coarse);
  auto tangential_motion = [&](double weight) {
    EnhancementOptions o;
    o.iterations = 3;
    o.tangential_weight = weight;
    o.anchor_wavelength_frac = 0;
    const auto r = EnhanceGeometry(coarse, {FaceNormals(truth), {}}, o);
    EXPECT_TRUE(r.ok());
    double sum = 0;
    for (size_t i = 0; i < coarse.vertices.size(); ++i) {
      const Eigen::Vector3d d = r->mesh.vertices[i] - coarse.vertices[i];
      sum += (d - d.dot(coarse.normals[i]) * coarse.normals[i]).squaredNorm();
    }
    return std::sqrt(sum / coarse.vertices.size()) / MeanEdgeLength(coarse);
  };
  const double free = tangential_motion(0), held = tangential_motion(10);
  std::cout << "rms tangential motion: " << free << " edges free, " << held << " held\n";
  EXPECT_LT(held, 0.3 * free);
}

// `motion = normal`: each step moves every vertex along its normal only (no low band removed).
TEST(Enhancement, NormalMotionStaysOnTheNormals) {
  const Mesh truth = MakeBumpy(3);
  Mesh coarse = truth;
  ASSERT_TRUE(SmoothMesh({.sigma = 4 * MeanEdgeLength(truth)}, &coarse).ok());
  ComputeVertexNormals(&coarse);
  EnhancementOptions o;
  o.iterations = 1;
  o.motion = "normal";
  o.anchor_wavelength_frac = 0;
  const auto r = EnhanceGeometry(coarse, {FaceNormals(truth), {}}, o);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  double along = 0, across = 0;
  for (size_t i = 0; i < coarse.vertices.size(); ++i) {
    const Eigen::Vector3d d = r->mesh.vertices[i] - coarse.vertices[i];
    along = std::max(along, std::abs(d.dot(coarse.normals[i])));
    across = std::max(across, (d - d.dot(coarse.normals[i]) * coarse.normals[i]).norm());
  }
  EXPECT_GT(along, 0.05 * MeanEdgeLength(coarse));
  EXPECT_LT(across, 1e-9);
}

// Two solver settings on the smoothed bumpy sphere toward the truth's face normals (weighted, a
// seventh of the faces at weight 0), free and along the normals: the five steps' energies agree
// within `relative` of each step's initial energy, the meshes within `edges` edge lengths, and
// the vertices move (by more than 0.05 edge).
void ExpectSameSteps(const EnhancementOptions& first, const EnhancementOptions& second, double relative, double edges) {
  const Mesh truth = MakeBumpy(4);
  Mesh coarse = truth;
  ASSERT_TRUE(SmoothMesh({.sigma = 4 * MeanEdgeLength(truth)}, &coarse).ok());
  FaceTargets targets{FaceNormals(truth), std::vector<double>(truth.faces.size())};
  for (size_t f = 0; f < targets.weights.size(); ++f) targets.weights[f] = f % 7 == 0 ? 0.0 : 0.5 + (f % 3);
  const double edge = MeanEdgeLength(coarse);
  for (const std::string motion : {"free", "normal"}) {
    EnhancementOptions a_options = first, b_options = second;
    a_options.motion = b_options.motion = motion;
    const auto a = EnhanceGeometry(coarse, targets, a_options);
    const auto b = EnhanceGeometry(coarse, targets, b_options);
    ASSERT_TRUE(a.ok()) << a.status().ToString();
    ASSERT_TRUE(b.ok()) << b.status().ToString();
    ASSERT_EQ(a->steps.size(), b->steps.size());
    for (size_t k = 0; k < a->steps.size(); ++k) {
      EXPECT_NEAR(b->steps[k].initial_cost, a->steps[k].initial_cost, relative * a->steps[k].initial_cost) << motion;
      EXPECT_NEAR(b->steps[k].final_cost, a->steps[k].final_cost, relative * a->steps[k].initial_cost) << motion;
      EXPECT_LT(b->steps[k].final_cost, 0.999 * b->steps[k].initial_cost) << motion;
    }
    double largest = 0, moved = 0;
    for (size_t i = 0; i < coarse.vertices.size(); ++i) {
      largest = std::max(largest, (a->mesh.vertices[i] - b->mesh.vertices[i]).norm());
      moved = std::max(moved, (a->mesh.vertices[i] - coarse.vertices[i]).norm());
    }
    std::cout << motion << ": " << largest / edge << " edges apart, moved up to " << moved / edge << " edges\n";
    EXPECT_LT(largest, edges * edge) << motion;
    EXPECT_GT(moved, 0.05 * edge) << motion;
  }
}

// The direct solver (normal equations assembled from the cost functors' Jacobians, the analysis
// reused between steps) and Ceres' sparse normal Cholesky minimise the same energy: five steps of
// each, free and along the normals, with weighted targets and the low band removed, end at the
// same mesh within 1e-6 of an edge and the same energies within 1e-6 relative.
TEST(Enhancement, DirectSolverMatchesCeres) {
  EnhancementOptions ceres_options;
  ceres_options.linear_solver = "cholesky";
  EnhancementOptions direct;
  direct.linear_solver = "direct";
  ExpectSameSteps(ceres_options, direct, 1e-6, 1e-6);
}

// The direct solver's blocks summed in two parts side by side give the step of one part: the
// same costs and positions up to the order of the sums.
TEST(Enhancement, DirectSolverInPartsMatchesOnePart) {
  if (std::thread::hardware_concurrency() < 2) GTEST_SKIP() << "one core: the direct solver runs in one part";
  EnhancementOptions one, two;
  one.threads = 1;
  two.threads = 2;
  ExpectSameSteps(one, two, 1e-10, 1e-9);
}

// One EnhancementFactorCache over meshes of different connectivity (and an unused vertex, which
// stays put): each direct step matches Ceres' on its own mesh, so a stale pattern is never used.
TEST(Enhancement, DirectSolverCacheFollowsTheConnectivity) {
  EnhancementFactorCache cache;
  EnhancementOptions direct, ceres_options;
  ceres_options.linear_solver = "cholesky";
  for (const int level : {3, 4, 3}) {
    const Mesh truth = MakeBumpy(level);
    Mesh coarse = truth;
    ASSERT_TRUE(SmoothMesh({.sigma = 4 * MeanEdgeLength(truth)}, &coarse).ok());
    coarse.vertices.emplace_back(5, 5, 5);  // used by no face
    coarse.normals.clear();
    ComputeVertexNormals(&coarse);
    const FaceTargets targets{FaceNormals(truth), {}};
    Mesh a, b;
    ASSERT_TRUE(EnhanceStep(coarse, coarse.vertices, targets, 0.01, ceres_options, nullptr, nullptr, &a).ok());
    const auto step = EnhanceStep(coarse, coarse.vertices, targets, 0.01, direct, nullptr, &cache, &b);
    ASSERT_TRUE(step.ok()) << step.status().ToString();
    double largest = 0;
    for (size_t i = 0; i < coarse.vertices.size(); ++i)
      largest = std::max(largest, (a.vertices[i] - b.vertices[i]).norm());
    EXPECT_LT(largest, 1e-6 * MeanEdgeLength(truth)) << "level " << level;
    EXPECT_EQ(b.vertices.back(), Eigen::Vector3d(5, 5, 5));
  }
}

// The low-band filter's analysis serves the `normal` motion's steps, whose pattern it has: a
// cache that adopts it analyses nothing and gives the same steps, to the last bit, as one that
// analyses for itself. The `free` motion's pattern is another: it analyses anew, with the same
// result. An analysis is taken once.
TEST(Enhancement, TheFiltersAnalysisServesTheSteps) {
  const Mesh truth = MakeBumpy(3);
  Mesh coarse = truth;
  ASSERT_TRUE(SmoothMesh({.sigma = 4 * MeanEdgeLength(truth)}, &coarse).ok());
  coarse.normals.clear();
  ComputeVertexNormals(&coarse);
  const FaceTargets targets{FaceNormals(truth), {}};
  for (const std::string motion : {"normal", "free"}) {
    EnhancementOptions options;
    options.motion = motion;
    auto filter = DisplacementHighPass::Create(coarse, 0.33, "normal");
    ASSERT_TRUE(filter.ok());
    EnhancementFactorCache adopted, own;
    adopted.AdoptAnalysis(filter->TakeAnalysis());
    Mesh a = coarse, b = coarse;
    for (int step = 0; step < 2; ++step) {
      Mesh next_a, next_b;
      const auto step_a = EnhanceStep(a, coarse.vertices, targets, 0.01, options, &*filter, &adopted, &next_a);
      ASSERT_TRUE(step_a.ok()) << step_a.status().ToString();
      ASSERT_TRUE(EnhanceStep(b, coarse.vertices, targets, 0.01, options, &*filter, &own, &next_b).ok());
      a = std::move(next_a);
      b = std::move(next_b);
    }
    EXPECT_EQ(adopted.analyses(), motion == "normal" ? 0 : 1) << motion;
    EXPECT_EQ(own.analyses(), 1) << motion;
    double largest = 0;
    for (size_t i = 0; i < a.vertices.size(); ++i) largest = std::max(largest, (a.vertices[i] - b.vertices[i]).norm());
    EXPECT_EQ(largest, 0.0) << motion;
    EXPECT_GT((a.vertices[0] - coarse.vertices[0]).norm() + (a.vertices[7] - coarse.vertices[7]).norm(), 0.0);
    EnhancementFactorCache second;
    second.AdoptAnalysis(filter->TakeAnalysis());  // already taken: an empty solver
    Mesh next;
    ASSERT_TRUE(EnhanceStep(coarse, coarse.vertices, targets, 0.01, options, &*filter, &second, &next).ok());
    EXPECT_EQ(second.analyses(), 1) << motion;
  }
}

TEST(Enhancement, BadInputs) {
  const Mesh sphere = MakeSphere(2);
  const FaceTargets own{FaceNormals(sphere), {}};
  EXPECT_EQ(EnhanceGeometry(sphere, {{Eigen::Vector3d::UnitZ()}, {}}, {}).status().code(), StatusCode::kInvalidInput);
  EXPECT_EQ(EnhanceGeometry(sphere, own, {.position_weight = 0}).status().message(),
            "position_weight: must be > 0, got 0.0");
  EXPECT_EQ(EnhanceGeometry(sphere, own, {.iterations = 0}).status().message(), "iterations: must be >= 1, got 0");
  EnhancementOptions motion;
  motion.motion = "sideways";
  EXPECT_EQ(EnhanceGeometry(sphere, own, motion).status().message(),
            "motion: must be 'free' or 'normal', got 'sideways'");
  FaceTargets not_unit = own;
  not_unit.normals[3] *= 2;
  EXPECT_EQ(EnhanceGeometry(sphere, not_unit, {}).status().message(),
            "enhancement: the target normal of face 3 is not a unit vector");
  FaceTargets weights = own;
  weights.weights.assign(own.normals.size(), 1.0);
  weights.weights[5] = -1;
  EXPECT_EQ(EnhanceGeometry(sphere, weights, {}).status().message(),
            "enhancement: the target weight of face 5 is not >= 0");
}

}  // namespace
}  // namespace m23
