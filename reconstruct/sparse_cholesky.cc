#include "reconstruct/sparse_cholesky.h"

#include <Eigen/CholmodSupport>
#include <algorithm>
#include <mutex>
#include <vector>

// OpenBLAS's own interface (its cblas.h, which would clash with other BLAS headers, declares it).
extern "C" void openblas_set_num_threads(int threads);

namespace m23 {

namespace {

// Eigen's wrapper with one more operation: dropping the numeric factor while keeping the symbolic
// one (CHOLMOD converts the factor to its pattern), so that a kept analysis costs no memory for
// the factor's values between solves.
class KeptAnalysisLLT : public Eigen::CholmodSupernodalLLT<Eigen::SparseMatrix<double>, Eigen::Lower> {
 public:
  bool ReleaseNumeric() {
    if (!m_cholmodFactor) return true;
    return ToPattern(m_cholmodFactor);
  }
  // Takes a copy of `other`'s analysis (its symbolic factor): as if analyzePattern had been called
  // on a matrix of its pattern.
  bool CopyAnalysisFrom(KeptAnalysisLLT& other) {
    if (!other.m_analysisIsOk || !other.m_cholmodFactor) return false;
    cholmod_factor* copy = cholmod_copy_factor(other.m_cholmodFactor, &cholmod());
    if (!copy) return false;
    if (copy->xtype != CHOLMOD_PATTERN && !ToPattern(copy)) {
      cholmod_free_factor(&copy, &cholmod());
      return false;
    }
    if (m_cholmodFactor) cholmod_free_factor(&m_cholmodFactor, &cholmod());
    m_cholmodFactor = copy;
    m_isInitialized = true;
    m_info = Eigen::Success;
    m_analysisIsOk = true;
    m_factorizationIsOk = false;
    return true;
  }

 private:
  bool ToPattern(cholmod_factor* factor) {
    return cholmod_change_factor(CHOLMOD_PATTERN, /*to_ll=*/1, /*to_super=*/1, /*to_packed=*/1, /*to_monotonic=*/1,
                                 factor, &cholmod()) != 0;
  }
};

// OpenBLAS (CMakeLists.txt) on the calling thread only. The merge pipeline factorises on one
// thread while its own work runs on the other core (the low-band filter's factorisation beside a
// step's assembly and factorisation); OpenBLAS's threads would take that core, and measured at a
// million vertices they gained the factorisation nothing (3.1 to 3.7 s a step either way), while
// spinning between calls (the process's system time 28 s to 15 s; docs/baselines.md, Scale).
void BlasOnTheCallingThread() {
  static std::once_flag once;
  std::call_once(once, [] { openblas_set_num_threads(1); });
}

}  // namespace

struct SparseCholesky::Impl {
  Impl() { BlasOnTheCallingThread(); }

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

Status SparseCholesky::Analyze(const Eigen::SparseMatrix<double>& lower, const std::string& what) {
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
  return Status::Ok();
}

Status SparseCholesky::Factorize(const Eigen::SparseMatrix<double>& lower, const std::string& what) {
  M23_RETURN_IF_ERROR(Analyze(lower, what));
  Impl& impl = *impl_;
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

StatusOr<SparseCholesky> SparseCholesky::CopyAnalysis() const {
  SparseCholesky copy;
  if (!impl_->analysed) return copy;  // nothing to share: its first Factorize analyses
  if (!copy.impl_->solver.CopyAnalysisFrom(impl_->solver)) {
    return Failed(impl_->what + ": copying the sparse Cholesky's analysis failed");
  }
  copy.impl_->outer = impl_->outer;
  copy.impl_->inner = impl_->inner;
  copy.impl_->analysed = true;
  copy.impl_->what = impl_->what;
  return copy;
}

void SparseCholesky::ReleaseFactor() {
  impl_->factorised = false;
  if (impl_->analysed && !impl_->solver.ReleaseNumeric()) impl_->analysed = false;  // analyse again next time
}

int SparseCholesky::analyses() const {
  return impl_->analyses;
}

}  // namespace m23
