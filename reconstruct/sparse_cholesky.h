// A sparse Cholesky factorisation (CHOLMOD, supernodal) that keeps its symbolic analysis (the
// fill-reducing ordering and the supernodes) while the matrix's sparsity stays the same. The merge
// pipeline solves systems of one pattern at every step (the blend's face graph, the enhancement's
// normal equations): at a million vertices the analysis is 1.4 to 2.4 s of each 8 to 11 s solve.
#pragma once

#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <memory>
#include <string>

#include "core/status.h"

namespace m23 {

class SparseCholesky {
 public:
  SparseCholesky();
  SparseCholesky(SparseCholesky&&) noexcept;
  SparseCholesky& operator=(SparseCholesky&&) noexcept;
  ~SparseCholesky();

  /// Factorises the symmetric positive definite matrix whose lower triangle `lower` holds (a
  /// compressed column-major matrix; entries above the diagonal are ignored). The analysis is
  /// made again only when the pattern differs from the last one's. `what` names the system in
  /// errors, e.g. "blending".
  Status Factorize(const Eigen::SparseMatrix<double>& lower, const std::string& what);
  /// Makes the symbolic analysis of `lower` (the first half of Factorize) without factorising.
  Status Analyze(const Eigen::SparseMatrix<double>& lower, const std::string& what);
  /// A solver that holds a copy of this one's analysis (not its numeric factor), for another
  /// matrix of the same pattern: its first Factorize makes none. Copying after a factorisation
  /// copies the factor's values too, for a moment; before one, only the analysis is copied.
  StatusOr<SparseCholesky> CopyAnalysis() const;
  /// Solves A X = B with the last factorisation. Not thread-safe (CHOLMOD's workspace is shared).
  StatusOr<Eigen::MatrixXd> Solve(const Eigen::MatrixXd& rhs) const;
  /// Frees the numeric factor (the largest part of the memory), keeping the analysis for the next
  /// Factorize; Solve then needs a new Factorize.
  void ReleaseFactor();
  /// How many symbolic analyses were made (1 while the pattern stays).
  int analyses() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace m23
