#include "reconstruct/sparse_cholesky.h"

#include <Eigen/CholmodSupport>
#include <algorithm>
#include <vector>

namespace m23 {

namespace {

// Eigen's wrapper with one more operation: dropping the numeric factor while keeping the symbolic
// one (CHOLMOD converts the factor to its pattern), so that a kept analysis costs no memory for
// the factor's values between solves.
class KeptAnalysisLLT : public Eigen::CholmodSupernodalLLT<Eigen::SparseMatrix<double>, Eigen::Lower> {
 public:
  bool ReleaseNumeric() {
    if (!m_cholmodFactor) return true;
    return cholmod_change_factor(CHOLMOD_PATTERN, /*to_ll=*/1, /*to_super=*/1, /*to_packed=*/1, /*to_monotonic=*/1,
                                 m_cholmodFactor, &cholmod()) != 0;
  }
};

}  // namespace

struct SparseCholesky::Impl {
  KeptAnalysisLLT solver;
  std::vector<int> outer, inner;  // the pattern of the last analysis
  bool analysed = false;
  bool factorised = false;
  std::string what = "sparse Cholesky";
  int analyses = 0;

  bool SamePattern(const Eigen::SparseMatrix<double>& a) const {
    const auto n = static_cast<size_t>(a.outerSize());
    const auto nnz = static_cast<size_t>(a.nonZeros());
    return analysed && outer.size() == n + 1 && inner.size() == nnz &&
           std::equal(outer.begin(), outer.end(), a.outerIndexPtr()) &&
           std::equal(inner.begin(), inner.end(), a.innerIndexPtr());
  }
};

SparseCholesky::SparseCholesky() : impl_(std::make_unique<Impl>()) {}
SparseCholesky::SparseCholesky(SparseCholesky&&) noexcept = default;
SparseCholesky& SparseCholesky::operator=(SparseCholesky&&) noexcept = default;
SparseCholesky::~SparseCholesky() = default;

Status SparseCholesky::Factorize(const Eigen::SparseMatrix<double>& lower, const std::string& what) {
  Impl& impl = *impl_;
  impl.what = what;
  impl.factorised = false;
  if (!lower.isCompressed() || lower.rows() != lower.cols()) {
    return InvalidInput(what + ": the sparse Cholesky needs a square compressed matrix");
  }
  if (!impl.SamePattern(lower)) {
    impl.solver.analyzePattern(lower);
    if (impl.solver.info() != Eigen::Success) {
      impl.analysed = false;
      return Failed(what + ": the symbolic analysis of the sparse Cholesky failed");
    }
    impl.outer.assign(lower.outerIndexPtr(), lower.outerIndexPtr() + lower.outerSize() + 1);
    impl.inner.assign(lower.innerIndexPtr(), lower.innerIndexPtr() + lower.nonZeros());
    impl.analysed = true;
    ++impl.analyses;
  }
  impl.solver.factorize(lower);
  if (impl.solver.info() != Eigen::Success) {
    return Failed(what + ": the sparse Cholesky factorisation failed (the matrix is not positive definite)");
  }
  impl.factorised = true;
  return Status::Ok();
}

StatusOr<Eigen::MatrixXd> SparseCholesky::Solve(const Eigen::MatrixXd& rhs) const {
  if (!impl_->factorised) return Failed(impl_->what + ": solve before a successful factorisation");
  Eigen::MatrixXd x = impl_->solver.solve(rhs);
  if (impl_->solver.info() != Eigen::Success || !x.allFinite())
    return Failed(impl_->what + ": the sparse solve failed");
  return x;
}

void SparseCholesky::ReleaseFactor() {
  impl_->factorised = false;
  if (impl_->analysed && !impl_->solver.ReleaseNumeric()) impl_->analysed = false;  // analyse again next time
}

int SparseCholesky::analyses() const {
  return impl_->analyses;
}

}  // namespace m23
