// Pinhole camera with OpenCV's distortion model (k1, k2, p1, p2, k3).
//
// Pixel coordinates put the centre of the top-left pixel at (0, 0), as OpenCV does. Camera frame:
// x right, y down, z forward (docs/conventions.md).
#pragma once

#include <Eigen/Core>
#include <array>
#include <string>
#include <vector>

#include "core/geometry.h"
#include "core/json.h"
#include "core/status.h"

namespace m23 {

/// Intrinsics of one camera.
struct CameraIntrinsics {
  int width = 0;                                       ///< Image width in pixels (> 0).
  int height = 0;                                      ///< Image height in pixels (> 0).
  double fx = 0;                                       ///< Focal length in pixels along x (> 0).
  double fy = 0;                                       ///< Focal length in pixels along y (> 0).
  double cx = 0;                                       ///< Principal point x in pixels.
  double cy = 0;                                       ///< Principal point y in pixels.
  std::array<double, 5> distortion = {0, 0, 0, 0, 0};  ///< OpenCV k1, k2, p1, p2, k3.

  /// A distortion-free camera of the given size whose horizontal field of view is `fov_x_deg`.
  static CameraIntrinsics FromFieldOfView(int width, int height, double fov_x_deg);

  /// Error naming the field when a value is out of range or not finite.
  Status Check() const;

  bool HasDistortion() const;

  /// Pixel of a point in the camera frame (z > 0), distortion applied.
  Eigen::Vector2d Project(const Eigen::Vector3d& x_in_cam) const;
  /// Many points at once (faster than calling Project in a loop).
  std::vector<Eigen::Vector2d> ProjectMany(const std::vector<Eigen::Vector3d>& x_in_cam) const;

  /// Ray direction (z = 1) through a pixel, distortion removed.
  Eigen::Vector3d Unproject(const Eigen::Vector2d& pixel) const;
  /// Ray directions (z = 1) through every pixel centre, row-major (width * height entries).
  std::vector<Eigen::Vector3d> PixelRays() const;

  /// The same camera for an image scaled by `factor` (e.g. 0.5 for a pyramid level).
  CameraIntrinsics Scaled(double factor) const;
};

Json CameraIntrinsicsToJson(const CameraIntrinsics& intrinsics);
StatusOr<CameraIntrinsics> CameraIntrinsicsFromJson(const Json& json, const std::string& context);

}  // namespace m23
