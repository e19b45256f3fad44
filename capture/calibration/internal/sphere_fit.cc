#include "capture/calibration/internal/sphere_fit.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <functional>

namespace m23 {
namespace {

// Median of |values| (copies).
double MedianAbs(std::vector<double> values) {
  if (values.empty()) return 0;
  for (double& v : values) v = std::abs(v);
  const size_t mid = values.size() / 2;
  std::nth_element(values.begin(), values.begin() + mid, values.end());
  return values[mid];
}

// A robust Gauss-Newton solver for three parameters. `residual(i, &J)` gives point i's residual and
// its Jacobian row at the current state; `update(delta)` applies a step. Huber weights by IRLS
// (Holland and Welsch 1977), then the MAD cutoff removes outliers and the fit is repeated once on
// the inliers. Returns false when the normal equations are singular.
struct RobustSolver {
  int count = 0;
  std::function<double(int, Eigen::Vector3d*)> residual;
  std::function<void(const Eigen::Vector3d&)> update;

  bool Solve(const RobustFitOptions& options, std::vector<bool>* inliers, double* rms, int* inlier_count) {
    inliers->assign(count, true);
    for (int round = 0; round < 2; ++round) {
      for (int iteration = 0; iteration < options.iterations; ++iteration) {
        Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
        Eigen::Vector3d b = Eigen::Vector3d::Zero();
        for (int i = 0; i < count; ++i) {
          if (!(*inliers)[i]) continue;
          Eigen::Vector3d j;
          const double r = residual(i, &j);
          const double w = std::abs(r) <= options.huber_scale ? 1.0 : options.huber_scale / std::abs(r);
          a += w * j * j.transpose();
          b -= w * j * r;
        }
        Eigen::LDLT<Eigen::Matrix3d> ldlt(a);
        if (ldlt.info() != Eigen::Success || !(std::abs(a.determinant()) > 1e-300)) return false;
        const Eigen::Vector3d delta = ldlt.solve(b);
        if (!delta.allFinite()) return false;
        update(delta);
        if (delta.norm() < 1e-12) break;
      }
      std::vector<double> residuals(count);
      for (int i = 0; i < count; ++i) residuals[i] = residual(i, nullptr);
      if (round == 1) break;
      const double cutoff = std::max(options.cutoff_min, options.outlier_cutoff * 1.4826 * MedianAbs(residuals));
      int kept = 0;
      for (int i = 0; i < count; ++i) kept += ((*inliers)[i] = std::abs(residuals[i]) <= cutoff) ? 1 : 0;
      if (kept < 3) return false;
    }
    double sum = 0;
    int n = 0;
    for (int i = 0; i < count; ++i) {
      if (!(*inliers)[i]) continue;
      const double r = residual(i, nullptr);
      sum += r * r;
      ++n;
    }
    *inlier_count = n;
    *rms = n > 0 ? std::sqrt(sum / n) : 0;
    return n >= 3;
  }
};

}  // namespace

CircleFit FitCircle(const std::vector<Eigen::Vector2d>& points, const RobustFitOptions& options) {
  CircleFit fit;
  const int n = static_cast<int>(points.size());
  if (n < 3) return fit;
  // Kasa (1976): x^2 + y^2 + D x + E y + F = 0 in least squares, centred for conditioning.
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const auto& p : points) mean += p;
  mean /= n;
  Eigen::MatrixXd a(n, 3);
  Eigen::VectorXd b(n);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d q = points[i] - mean;
    a.row(i) << q.x(), q.y(), 1.0;
    b[i] = -q.squaredNorm();
  }
  const Eigen::Vector3d def = a.colPivHouseholderQr().solve(b);
  Eigen::Vector2d center = mean - 0.5 * def.head<2>();
  const double r2 = 0.25 * def.head<2>().squaredNorm() - def[2];
  if (!(r2 > 0) || !center.allFinite()) return fit;
  double radius = std::sqrt(r2);

  RobustSolver solver;
  solver.count = n;
  solver.residual = [&](int i, Eigen::Vector3d* j) {
    const Eigen::Vector2d d = points[i] - center;
    const double dist = std::max(d.norm(), 1e-12);
    if (j) *j << -d.x() / dist, -d.y() / dist, -1.0;
    return dist - radius;
  };
  solver.update = [&](const Eigen::Vector3d& delta) {
    center += delta.head<2>();
    radius += delta[2];
  };
  fit.ok = solver.Solve(options, &fit.inlier_mask, &fit.rms_residual, &fit.inliers) && radius > 0;
  fit.center = center;
  fit.radius = radius;
  return fit;
}

ConeFit FitTangentCone(const std::vector<Eigen::Vector3d>& rays, const RobustFitOptions& options) {
  ConeFit fit;
  const int n = static_cast<int>(rays.size());
  if (n < 3) return fit;
  // Algebraic start: the tips of the unit rays lie on the plane u . axis = cos(half_angle).
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& u : rays) mean += u;
  mean /= n;
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (const auto& u : rays) scatter += (u - mean) * (u - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(scatter);
  Eigen::Vector3d axis = eigen.eigenvectors().col(0);
  if (axis.dot(mean) < 0) axis = -axis;
  double half_angle = std::acos(std::clamp(axis.dot(mean), -1.0, 1.0));
  if (!axis.allFinite() || !(half_angle > 0)) return fit;

  // Geometric fit on the manifold: the axis moves in its tangent plane (t1, t2), renormalised.
  Eigen::Vector3d t1, t2;
  auto tangents = [&] {
    t1 = axis.unitOrthogonal();
    t2 = axis.cross(t1);
  };
  tangents();
  RobustSolver solver;
  solver.count = n;
  solver.residual = [&](int i, Eigen::Vector3d* j) {
    const double c = std::clamp(rays[i].dot(axis), -1.0, 1.0);
    const double s = std::max(std::sqrt(1 - c * c), 1e-12);
    if (j) *j << -rays[i].dot(t1) / s, -rays[i].dot(t2) / s, -1.0;
    return std::acos(c) - half_angle;
  };
  solver.update = [&](const Eigen::Vector3d& delta) {
    axis = (axis + delta[0] * t1 + delta[1] * t2).normalized();
    half_angle += delta[2];
    tangents();
  };
  fit.ok = solver.Solve(options, &fit.inlier_mask, &fit.rms_residual_rad, &fit.inliers) && half_angle > 0 &&
           half_angle < M_PI / 2;
  fit.axis = axis;
  fit.half_angle_rad = half_angle;
  return fit;
}

std::optional<double> IntersectRaySphere(const Eigen::Vector3d& direction, const Eigen::Vector3d& center,
                                         double radius) {
  // |t d - c|^2 = r^2  ->  t^2 - 2 t (d . c) + |c|^2 - r^2 = 0.
  const double b = direction.dot(center);
  const double disc = b * b - center.squaredNorm() + radius * radius;
  if (disc < 0) return std::nullopt;
  const double t = b - std::sqrt(disc);
  if (t <= 0) return std::nullopt;
  return t;
}

Eigen::Vector3d ReflectViewRay(const Eigen::Vector3d& view, const Eigen::Vector3d& normal) {
  return (view - 2 * normal.dot(view) * normal).normalized();
}

std::optional<Eigen::Vector3d> ClosestPointToLines(const std::vector<Eigen::Vector3d>& origins,
                                                   const std::vector<Eigen::Vector3d>& directions,
                                                   double* rms_distance) {
  Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (size_t k = 0; k < origins.size(); ++k) {
    const Eigen::Matrix3d projector = Eigen::Matrix3d::Identity() - directions[k] * directions[k].transpose();
    a += projector;
    b += projector * origins[k];
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(a);
  // Parallel lines leave A with a null direction: demand a well-conditioned system.
  if (origins.size() < 2 || !(eigen.eigenvalues()[0] > 1e-6 * eigen.eigenvalues()[2])) return std::nullopt;
  const Eigen::Vector3d p = a.ldlt().solve(b);
  double sum = 0;
  for (size_t k = 0; k < origins.size(); ++k) {
    const Eigen::Vector3d d = p - origins[k];
    sum += (d - d.dot(directions[k]) * directions[k]).squaredNorm();
  }
  if (rms_distance) *rms_distance = std::sqrt(sum / origins.size());
  return p;
}

}  // namespace m23
