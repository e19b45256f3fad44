#include "core/geometry.h"

#include <algorithm>
#include <cmath>

namespace m23 {

double RotationDifferenceDeg(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  const Eigen::AngleAxisd diff(a.conjugate() * b);
  double angle = std::abs(diff.angle());
  if (angle > M_PI) angle = 2 * M_PI - angle;
  return angle * 180.0 / M_PI;
}

Eigen::Quaterniond QuaternionFromAxisAngle(const Eigen::Vector3d& axis_angle) {
  const double angle = axis_angle.norm();
  if (angle < 1e-300) return Eigen::Quaterniond::Identity();
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle, axis_angle / angle));
}

Rigid3d LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, const Eigen::Vector3d& up) {
  const Eigen::Vector3d z = (target - eye).normalized();
  // Image y points down (away from `up`); x = y cross z = z cross up for a right-handed frame.
  Eigen::Vector3d x = z.cross(up);
  if (x.norm() < 1e-9) x = z.unitOrthogonal();
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d world_from_cam_rotation;
  world_from_cam_rotation.col(0) = x;
  world_from_cam_rotation.col(1) = y;
  world_from_cam_rotation.col(2) = z;
  const Eigen::Matrix3d cam_from_world_rotation = world_from_cam_rotation.transpose();
  return Rigid3d(Eigen::Quaterniond(cam_from_world_rotation), -(cam_from_world_rotation * eye));
}

Json Vector3ToJson(const Eigen::Vector3d& v) {
  return Json::array({v.x(), v.y(), v.z()});
}

Status GetJsonVector3(const Json& object, const std::string& key, const std::string& context, Eigen::Vector3d* out) {
  if (!object.is_object()) return InvalidInput(context + ": expected a JSON object");
  auto it = object.find(key);
  if (it == object.end()) return InvalidInput(context + ": missing field '" + key + "'");
  if (!it->is_array() || it->size() != 3)
    return InvalidInput(context + ": '" + key + "' must be an array of 3 numbers");
  for (int k = 0; k < 3; ++k) {
    if (!(*it)[k].is_number()) return InvalidInput(context + ": '" + key + "' must be an array of 3 numbers");
    (*out)[k] = (*it)[k].get<double>();
    if (!std::isfinite((*out)[k])) return InvalidInput(context + ": '" + key + "' is not finite");
  }
  return Status::Ok();
}

Json Rigid3dToJson(const Rigid3d& pose) {
  const Eigen::Matrix3d r = pose.RotationMatrix();
  Json rows = Json::array();
  for (int i = 0; i < 3; ++i) rows.push_back({r(i, 0), r(i, 1), r(i, 2)});
  return {{"rotation", rows}, {"translation", {pose.translation.x(), pose.translation.y(), pose.translation.z()}}};
}

StatusOr<Rigid3d> Rigid3dFromJson(const Json& json, const std::string& context) {
  std::vector<std::vector<double>> rows;
  std::vector<double> t;
  M23_RETURN_IF_ERROR(GetJsonField(json, "rotation", context, &rows));
  M23_RETURN_IF_ERROR(GetJsonField(json, "translation", context, &t));
  if (rows.size() != 3 || std::any_of(rows.begin(), rows.end(), [](const auto& r) { return r.size() != 3; })) {
    return InvalidInput(context + ": 'rotation' must be a 3x3 array of rows");
  }
  if (t.size() != 3) return InvalidInput(context + ": 'translation' must have 3 numbers");
  Eigen::Matrix3d r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r(i, j) = rows[i][j];
  if (!r.allFinite() || (r.transpose() * r - Eigen::Matrix3d::Identity()).norm() > 1e-6 || r.determinant() < 0) {
    return InvalidInput(context + ": 'rotation' is not a rotation matrix (orthonormal, determinant +1)");
  }
  const Eigen::Vector3d translation(t[0], t[1], t[2]);
  if (!translation.allFinite()) return InvalidInput(context + ": 'translation' is not finite");
  return Rigid3d(Eigen::Quaterniond(r), translation);
}

double AngleBetweenDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const double na = a.norm(), nb = b.norm();
  if (na == 0 || nb == 0) return 0;
  // atan2 of cross and dot is accurate for small angles, unlike acos of the dot.
  return std::atan2(a.cross(b).norm(), a.dot(b)) * 180.0 / M_PI;
}

}  // namespace m23
