#include "reconstruct/sparse_cholesky.h"

#include <gtest/gtest.h>

#include <random>
#include <vector>

namespace m23 {
namespace {

// The lower triangle of a random SPD matrix on a ring-with-chords graph: diag + weighted Laplacian.
Eigen::SparseMatrix<double> RingSystem(int n, double diagonal, int chord, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> weight(0.5, 2.0);
  std::vector<Eigen::Triplet<double>> t;
  for (int i = 0; i < n; ++i) t.emplace_back(i, i, diagonal);
  auto link = [&](int i, int j) {
    const double w = weight(rng);
    t.emplace_back(i, i, w);
    t.emplace_back(j, j, w);
    t.emplace_back(std::max(i, j), std::min(i, j), -w);
  };
  for (int i = 0; i < n; ++i) link(i, (i + 1) % n);
  if (chord > 0)
    for (int i = 0; i < n; i += 3) link(i, (i + chord) % n);
  Eigen::SparseMatrix<double> a(n, n);
  a.setFromTriplets(t.begin(), t.end());
  return a;
}

double Residual(const Eigen::SparseMatrix<double>& lower, const Eigen::MatrixXd& x, const Eigen::MatrixXd& b) {
  const Eigen::MatrixXd ax = lower.selfadjointView<Eigen::Lower>() * x;
  return (ax - b).norm() / b.norm();
}

// One analysis serves every factorisation of the same pattern, also after the numeric factor was
// released; a new pattern is analysed anew. Each solve meets its own system to 1e-10.
TEST(SparseCholesky, KeepsTheAnalysisWhileThePatternStays) {
  SparseCholesky factor;
  const Eigen::MatrixXd b = Eigen::MatrixXd::Random(500, 3);
  for (uint32_t seed = 1; seed <= 3; ++seed) {
    const Eigen::SparseMatrix<double> a = RingSystem(500, 0.1 * seed, 17, seed);
    ASSERT_TRUE(factor.Factorize(a, "test").ok());
    const auto x = factor.Solve(b);
    ASSERT_TRUE(x.ok()) << x.status().ToString();
    EXPECT_LT(Residual(a, *x, b), 1e-10) << seed;
    factor.ReleaseFactor();
    EXPECT_FALSE(factor.Solve(b).ok()) << "a solve after ReleaseFactor must refuse";
  }
  EXPECT_EQ(factor.analyses(), 1);
  const Eigen::SparseMatrix<double> other = RingSystem(500, 1.0, 29, 7);
  ASSERT_TRUE(factor.Factorize(other, "test").ok());
  const auto x = factor.Solve(b);
  ASSERT_TRUE(x.ok());
  EXPECT_LT(Residual(other, *x, b), 1e-10);
  EXPECT_EQ(factor.analyses(), 2);
}

// A copy of an analysis serves another matrix of the same pattern without an analysis of its
// own, whether copied before the first factorisation or after; a matrix of another pattern is
// analysed anew. Each solve meets its own system to 1e-10.
TEST(SparseCholesky, ACopiedAnalysisServesTheSamePattern) {
  const Eigen::MatrixXd b = Eigen::MatrixXd::Random(400, 2);
  const Eigen::SparseMatrix<double> first = RingSystem(400, 0.2, 13, 1), second = RingSystem(400, 0.7, 13, 2);
  for (const bool factorised_first : {false, true}) {
    SparseCholesky original;
    ASSERT_TRUE((factorised_first ? original.Factorize(first, "test") : original.Analyze(first, "test")).ok());
    EXPECT_EQ(original.analyses(), 1);
    auto copy = original.CopyAnalysis();
    ASSERT_TRUE(copy.ok()) << copy.status().ToString();
    ASSERT_TRUE(copy->Factorize(second, "test").ok());
    EXPECT_EQ(copy->analyses(), 0) << "the copied analysis serves";
    const auto x = copy->Solve(b);
    ASSERT_TRUE(x.ok());
    EXPECT_LT(Residual(second, *x, b), 1e-10);
    if (factorised_first) {  // the original keeps its own factor
      const auto y = original.Solve(b);
      ASSERT_TRUE(y.ok());
      EXPECT_LT(Residual(first, *y, b), 1e-10);
    }
    const Eigen::SparseMatrix<double> other = RingSystem(400, 0.5, 31, 3);
    ASSERT_TRUE(copy->Factorize(other, "test").ok());
    EXPECT_EQ(copy->analyses(), 1);
    const auto z = copy->Solve(b);
    ASSERT_TRUE(z.ok());
    EXPECT_LT(Residual(other, *z, b), 1e-10);
  }
  // Nothing analysed: the copy analyses at its first factorisation.
  auto empty = SparseCholesky().CopyAnalysis();
  ASSERT_TRUE(empty.ok());
  ASSERT_TRUE(empty->Factorize(first, "test").ok());
  EXPECT_EQ(empty->analyses(), 1);
}

TEST(SparseCholesky, RefusesWhatItCannotFactor) {
  SparseCholesky factor;
  EXPECT_EQ(factor.Solve(Eigen::MatrixXd::Ones(4, 1)).status().message(),
            "sparse Cholesky: solve before a successful factorisation");
  // A ring Laplacian with a negative diagonal shift is indefinite.
  const Eigen::SparseMatrix<double> indefinite = RingSystem(50, -1.0, 0, 3);
  const Status status = factor.Factorize(indefinite, "blending");
  EXPECT_EQ(status.code(), StatusCode::kFailed);
  EXPECT_EQ(status.message(),
            "blending: the sparse Cholesky factorisation failed (the matrix is not positive definite)");
  EXPECT_FALSE(factor.Solve(Eigen::MatrixXd::Ones(50, 1)).ok());
  Eigen::SparseMatrix<double> wide(3, 4);
  EXPECT_EQ(factor.Factorize(wide, "enhancement").code(), StatusCode::kInvalidInput);
}

}  // namespace
}  // namespace m23
