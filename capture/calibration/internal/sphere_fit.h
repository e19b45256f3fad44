// Geometry of calibration spheres: robust circle fits in the image, the cone of rays tangent to a
// sphere (its outline under a pinhole camera), ray-sphere intersection and mirror reflection
// (docs/light-calibration.md gives the energies and the references).
#pragma once

#include <Eigen/Core>
#include <optional>
#include <vector>

namespace m23 {

/// Robust-fit settings shared by the circle and the cone fit.
struct RobustFitOptions {
  double huber_scale = 0.5;     ///< Huber loss threshold, in the residual's unit (px, or rad for the cone).
  double outlier_cutoff = 3.0;  ///< Points beyond max(cutoff_min, outlier_cutoff * 1.4826 * MAD) are dropped.
  double cutoff_min = 1.0;      ///< Lower bound of the outlier cutoff, residual's unit.
  int iterations = 20;          ///< Gauss-Newton / IRLS iterations at most.
};

/// A circle fitted to points: `center`, `radius`, RMS geometric residual over the inliers.
struct CircleFit {
  Eigen::Vector2d center = Eigen::Vector2d::Zero();
  double radius = 0;
  double rms_residual = 0;        ///< Over the inliers, same unit as the points.
  int inliers = 0;                ///< Points kept by the outlier rejection.
  std::vector<bool> inlier_mask;  ///< Per input point.
  bool ok = false;                ///< False when fewer than 3 usable points or a degenerate set.
};

/// Kasa's algebraic fit (min sum (x^2 + y^2 + D x + E y + F)^2), then the geometric fit
/// min sum rho_Huber(|p_i - c| - r) by Gauss-Newton with IRLS weights, with outlier rejection by
/// the MAD of the residuals.
CircleFit FitCircle(const std::vector<Eigen::Vector2d>& points, const RobustFitOptions& options = {});

/// The cone through the camera centre tangent to a sphere: axis = unit direction to the sphere's
/// centre, half_angle = its angular radius (sin(half_angle) = radius / distance).
struct ConeFit {
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  double half_angle_rad = 0;
  double rms_residual_rad = 0;  ///< RMS angular residual over the inliers.
  int inliers = 0;
  std::vector<bool> inlier_mask;
  bool ok = false;
};

/// Fits the tangent cone to unit rays through outline points: algebraic start (the plane
/// u . axis = cos(half_angle) through the rays' tips, smallest eigenvector of their covariance),
/// then min sum rho_Huber(acos(u_i . axis) - half_angle) by Gauss-Newton with IRLS.
/// `options` are in radians.
ConeFit FitTangentCone(const std::vector<Eigen::Vector3d>& unit_rays, const RobustFitOptions& options);

/// First intersection t > 0 of the ray t * direction (from the origin; `direction` unit) with the
/// sphere |x - center| = radius; nullopt when the ray misses.
std::optional<double> IntersectRaySphere(const Eigen::Vector3d& direction, const Eigen::Vector3d& center,
                                         double radius);

/// Mirror reflection of the viewing ray: `view` is the unit ray from the camera toward the surface,
/// `normal` the outward unit normal; returns the unit direction from the surface toward the light,
/// l = view - 2 (n . view) n.
Eigen::Vector3d ReflectViewRay(const Eigen::Vector3d& view, const Eigen::Vector3d& normal);

/// The point closest, in least squares, to lines x = origin_k + s direction_k (directions unit):
/// min_P sum_k |(I - d_k d_k^T)(P - o_k)|^2. nullopt when the lines are (nearly) parallel.
/// `rms_distance` receives the RMS distance from P to the lines.
std::optional<Eigen::Vector3d> ClosestPointToLines(const std::vector<Eigen::Vector3d>& origins,
                                                   const std::vector<Eigen::Vector3d>& directions,
                                                   double* rms_distance);

}  // namespace m23
