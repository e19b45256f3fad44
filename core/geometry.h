// Rigid transforms and small geometry helpers.
//
// Names follow the convention of docs/conventions.md: `cam_from_world` maps a point in world
// coordinates to camera coordinates, x_in_cam = cam_from_world * x_in_world.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/json.h"
#include "core/status.h"

namespace m23 {

/// A rotation followed by a translation: y = rotation * x + translation.
struct Rigid3d {
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();  ///< Unit quaternion.
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Rigid3d() = default;
  Rigid3d(const Eigen::Quaterniond& r, const Eigen::Vector3d& t) : rotation(r.normalized()), translation(t) {}

  Eigen::Vector3d operator*(const Eigen::Vector3d& x) const { return rotation * x + translation; }
  Rigid3d operator*(const Rigid3d& other) const {
    return Rigid3d(rotation * other.rotation, rotation * other.translation + translation);
  }
  Rigid3d Inverse() const {
    const Eigen::Quaterniond inv = rotation.conjugate();
    return Rigid3d(inv, -(inv * translation));
  }
  Eigen::Matrix3d RotationMatrix() const { return rotation.toRotationMatrix(); }
};

/// Angle of the rotation a^-1 * b, in degrees.
double RotationDifferenceDeg(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b);

/// A rotation about `axis_angle`'s direction by its norm (radians); identity for zero.
Eigen::Quaterniond QuaternionFromAxisAngle(const Eigen::Vector3d& axis_angle);

/// The camera pose looking from `eye` at `target`, with `up` (world) pointing up in the image:
/// camera z toward the target, y down (OpenCV).
Rigid3d LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, const Eigen::Vector3d& up);

/// [x, y, z].
Json Vector3ToJson(const Eigen::Vector3d& v);

/// Reads a required field `key` of `object` as an array of 3 finite numbers; the error names
/// `context` and the field.
Status GetJsonVector3(const Json& object, const std::string& key, const std::string& context, Eigen::Vector3d* out);

/// {"rotation": 3x3 rows, "translation": [x, y, z]}.
Json Rigid3dToJson(const Rigid3d& pose);
/// Checks the rotation is orthonormal with determinant +1 (within 1e-6); errors name `context`.
StatusOr<Rigid3d> Rigid3dFromJson(const Json& json, const std::string& context);

/// Angle between two vectors in degrees (0 when either is zero).
double AngleBetweenDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b);

}  // namespace m23
