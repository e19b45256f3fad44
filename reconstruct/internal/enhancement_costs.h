// Cost functors of the geometry enhancement (reconstruct/enhancement.h). Internal: includes
// Ceres, so only enhancement.cc and the tests include it.
#pragma once

#include <ceres/ceres.h>

#include <Eigen/Core>

namespace m23::costs {

/// The three residuals r_k = factor N . (x_{k+1} - x_k) of a triangle (x_0, x_1, x_2): each edge
/// orthogonal to the face's target normal N (the linear normal constraint of Nehab et al. 2005,
/// section 4, with one target per face). factor = sqrt(weight) / scale.
struct FaceEdgesCost {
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
    return new ceres::AutoDiffCostFunction<FaceEdgesCost, 3, 3, 3, 3>(new FaceEdgesCost(normal, weight, scale));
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
    return new ceres::AutoDiffCostFunction<OrientationCost, 3, 3, 3, 3>(new OrientationCost(normal, area, weight));
  }

 private:
  Eigen::Vector3d normal_;
  double inv_, factor_;
};

/// Six residuals of one vertex x: sqrt(position_weight) (x - x0) / scale, the pull to its coarse
/// position, and sqrt(tangential_weight) (I - n n^T)(x - xk) / scale, the pull to its previous
/// position xk within the tangent plane of its previous normal n.
struct AnchorCost {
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
    return new ceres::AutoDiffCostFunction<AnchorCost, 6, 3>(
        new AnchorCost(x0, xk, n, position_weight, tangential_weight, scale));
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
