// Cost functors of the geometry enhancement (reconstruct/enhancement.h). Internal: includes
// Ceres, so only enhancement.cc and the tests include it.
#pragma once

#include <ceres/ceres.h>

#include <Eigen/Core>
#include <utility>

namespace m23::costs {

// Each functor below states its residual count (kResiduals) and how many corners (3-vectors) it
// reads (kCorners); its templated operator() is the one definition of its residuals, evaluated
// on doubles, on ceres::Jets for derivatives, and by Ceres itself (AutoDiff).

template <typename Cost, typename T, size_t... I>
bool CallCost(const Cost& cost, const T* const* corners, T* residuals, std::index_sequence<I...>) {
  return cost(corners[I]..., residuals);
}

/// The residuals at `corners` (Cost::kCorners pointers to 3 doubles).
template <typename Cost>
bool Residuals(const Cost& cost, const double* const* corners, double* residuals) {
  return CallCost(cost, corners, residuals, std::make_index_sequence<Cost::kCorners>());
}

/// The residuals and their Jacobian (row-major, kResiduals x 3 kCorners: corner k's coordinates in
/// columns 3k .. 3k+2) by forward-mode automatic differentiation on ceres::Jet, the derivatives
/// ceres::AutoDiffCostFunction takes, without building one: the direct solver evaluates millions
/// of blocks a step.
template <typename Cost>
bool Linearize(const Cost& cost, const double* const* corners, double* residuals, double* jacobian) {
  constexpr int kColumns = 3 * Cost::kCorners;
  using Jet = ceres::Jet<double, kColumns>;
  Jet x[Cost::kCorners][3];
  const Jet* at[Cost::kCorners];
  for (int k = 0; k < Cost::kCorners; ++k) {
    for (int c = 0; c < 3; ++c) x[k][c] = Jet(corners[k][c], 3 * k + c);
    at[k] = x[k];
  }
  Jet r[Cost::kResiduals];
  if (!CallCost(cost, at, r, std::make_index_sequence<Cost::kCorners>())) return false;
  for (int i = 0; i < Cost::kResiduals; ++i) {
    residuals[i] = r[i].a;
    for (int j = 0; j < kColumns; ++j) jacobian[i * kColumns + j] = r[i].v[j];
  }
  return true;
}

/// A Ceres cost function of the functor, for Ceres' solvers and its gradient checker.
template <typename Cost>
ceres::CostFunction* AutoDiff(const Cost& cost) {
  static_assert(Cost::kCorners == 1 || Cost::kCorners == 3, "a cost reads one corner or three");
  if constexpr (Cost::kCorners == 3) {
    return new ceres::AutoDiffCostFunction<Cost, Cost::kResiduals, 3, 3, 3>(new Cost(cost));
  } else {
    return new ceres::AutoDiffCostFunction<Cost, Cost::kResiduals, 3>(new Cost(cost));
  }
}

/// The three residuals r_k = factor N . (x_{k+1} - x_k) of a triangle (x_0, x_1, x_2): each edge
/// orthogonal to the face's target normal N (the linear normal constraint of Nehab et al. 2005,
/// section 4, with one target per face). factor = sqrt(weight) / scale.
struct FaceEdgesCost {
  static constexpr int kResiduals = 3, kCorners = 3;
  FaceEdgesCost(const Eigen::Vector3d& normal, double weight, double scale)
      : normal_(normal), factor_(std::sqrt(weight) / scale) {}
  template <typename T>
  bool operator()(const T* a, const T* b, const T* c, T* residual) const {
    const T* corners[3] = {a, b, c};
    for (int k = 0; k < 3; ++k) {
      const T* p = corners[k];
      const T* q = corners[(k + 1) % 3];
      residual[k] =
          T(factor_) * (T(normal_[0]) * (q[0] - p[0]) + T(normal_[1]) * (q[1] - p[1]) + T(normal_[2]) * (q[2] - p[2]));
    }
    return true;
  }
  static ceres::CostFunction* Create(const Eigen::Vector3d& normal, double weight, double scale) {
    return AutoDiff(FaceEdgesCost(normal, weight, scale));
  }

 private:
  Eigen::Vector3d normal_;
  double factor_;
};

/// The three residuals factor ((x_1 - x_0) x (x_2 - x_0) / (2 area) - N) of a triangle: its
/// vector area over a reference area (the face's at the previous step) against its target normal
/// N, factor = sqrt(weight). Unlike FaceEdgesCost, which a face and its mirror image satisfy
/// alike, it tells a folded face from an unfolded one, and it resists a face's shrinking. Bilinear
/// in the corners: each enhancement step takes one Gauss-Newton step of it.
struct OrientationCost {
  static constexpr int kResiduals = 3, kCorners = 3;
  OrientationCost(const Eigen::Vector3d& normal, double area, double weight)
      : normal_(normal), inv_(1.0 / (2 * area)), factor_(std::sqrt(weight)) {}
  template <typename T>
  bool operator()(const T* a, const T* b, const T* c, T* residual) const {
    const T u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    const T v[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    const T n[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]};
    for (int k = 0; k < 3; ++k) residual[k] = T(factor_) * (n[k] * T(inv_) - T(normal_[k]));
    return true;
  }
  static ceres::CostFunction* Create(const Eigen::Vector3d& normal, double area, double weight) {
    return AutoDiff(OrientationCost(normal, area, weight));
  }

 private:
  Eigen::Vector3d normal_;
  double inv_, factor_;
};

/// Six residuals of one vertex x: sqrt(position_weight) (x - x0) / scale, the pull to its coarse
/// position, and sqrt(tangential_weight) (I - n n^T)(x - xk) / scale, the pull to its previous
/// position xk within the tangent plane of its previous normal n.
struct AnchorCost {
  static constexpr int kResiduals = 6, kCorners = 1;
  AnchorCost(const Eigen::Vector3d& x0, const Eigen::Vector3d& xk, const Eigen::Vector3d& n, double position_weight,
             double tangential_weight, double scale)
      : x0_(x0),
        xk_(xk),
        n_(n),
        position_factor_(std::sqrt(position_weight) / scale),
        tangential_factor_(std::sqrt(tangential_weight) / scale) {}
  template <typename T>
  bool operator()(const T* x, T* residual) const {
    const T d[3] = {x[0] - T(xk_[0]), x[1] - T(xk_[1]), x[2] - T(xk_[2])};
    const T along = d[0] * T(n_[0]) + d[1] * T(n_[1]) + d[2] * T(n_[2]);
    for (int k = 0; k < 3; ++k) {
      residual[k] = T(position_factor_) * (x[k] - T(x0_[k]));
      residual[3 + k] = T(tangential_factor_) * (d[k] - along * T(n_[k]));
    }
    return true;
  }
  static ceres::CostFunction* Create(const Eigen::Vector3d& x0, const Eigen::Vector3d& xk, const Eigen::Vector3d& n,
                                     double position_weight, double tangential_weight, double scale) {
    return AutoDiff(AnchorCost(x0, xk, n, position_weight, tangential_weight, scale));
  }

 private:
  Eigen::Vector3d x0_, xk_, n_;
  double position_factor_, tangential_factor_;
};

/// The line x = origin + t direction through a vertex, as a Ceres manifold of tangent size 1:
/// `motion = normal` moves each vertex along its current normal only.
class LineManifold : public ceres::Manifold {
 public:
  explicit LineManifold(const Eigen::Vector3d& direction) : direction_(direction) {}
  int AmbientSize() const override { return 3; }
  int TangentSize() const override { return 1; }
  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override {
    for (int k = 0; k < 3; ++k) x_plus_delta[k] = x[k] + delta[0] * direction_[k];
    return true;
  }
  bool PlusJacobian(const double* /*x*/, double* jacobian) const override {
    for (int k = 0; k < 3; ++k) jacobian[k] = direction_[k];
    return true;
  }
  bool Minus(const double* y, const double* x, double* y_minus_x) const override {
    y_minus_x[0] = direction_.dot(Eigen::Vector3d(y[0] - x[0], y[1] - x[1], y[2] - x[2]));
    return true;
  }
  bool MinusJacobian(const double* /*x*/, double* jacobian) const override {
    for (int k = 0; k < 3; ++k) jacobian[k] = direction_[k];
    return true;
  }

 private:
  Eigen::Vector3d direction_;
};

}  // namespace m23::costs
