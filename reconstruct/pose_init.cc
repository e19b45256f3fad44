#include "reconstruct/pose_init.h"

#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>

namespace m23 {

StatusOr<PoseFromPoints> SolvePoseFromPoints(const std::vector<PointCorrespondence>& points,
                                             const CameraIntrinsics& intrinsics) {
  M23_RETURN_IF_ERROR(intrinsics.Check());
  if (points.size() < 4) {
    return InvalidInput("initial pose from points: " + std::to_string(points.size()) +
                        " correspondences, at least 4 needed");
  }
  // Degenerate when the 3D points lie on one line: the second singular value of their spread.
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : points) mean += p.point;
  mean /= static_cast<double>(points.size());
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (const auto& p : points) scatter += (p.point - mean) * (p.point - mean).transpose();
  const Eigen::Vector3d spread = Eigen::JacobiSVD<Eigen::Matrix3d>(scatter).singularValues();
  if (!(spread[0] > 0) || spread[1] < 1e-6 * spread[0]) {
    return InvalidInput("initial pose from points: the 3D points lie on one line (or coincide)");
  }
  std::vector<cv::Point3d> object;
  std::vector<cv::Point2d> image;
  for (const auto& p : points) {
    object.emplace_back(p.point.x(), p.point.y(), p.point.z());
    image.emplace_back(p.pixel.x(), p.pixel.y());
  }
  const cv::Matx33d k(intrinsics.fx, 0, intrinsics.cx, 0, intrinsics.fy, intrinsics.cy, 0, 0, 1);
  const cv::Mat distortion(intrinsics.distortion.size(), 1, CV_64F, const_cast<double*>(intrinsics.distortion.data()));
  cv::Mat rvec, tvec;
  // SQPnP: the global minimum of the reprojection error from 3 points up (EPnP is unreliable with
  // the four or five points a user picks).
  if (!cv::solvePnP(object, image, k, distortion, rvec, tvec, false, cv::SOLVEPNP_SQPNP)) {
    return InvalidInput("initial pose from points: solvePnP found no pose");
  }
  cv::solvePnPRefineLM(object, image, k, distortion, rvec, tvec);
  cv::Mat r;
  cv::Rodrigues(rvec, r);
  Eigen::Matrix3d rotation;
  cv::cv2eigen(r, rotation);
  PoseFromPoints result;
  result.cam_from_world = Rigid3d(Eigen::Quaterniond(rotation),
                                  Eigen::Vector3d(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2)));
  double sum = 0;
  for (const auto& p : points) {
    const Eigen::Vector3d x = result.cam_from_world * p.point;
    if (!(x.z() > 0)) {
      return InvalidInput(
          "initial pose from points: the solved pose puts a point behind the camera (check the "
          "correspondences)");
    }
    const double e = (intrinsics.Project(x) - p.pixel).norm();
    sum += e * e;
    result.max_reprojection_px = std::max(result.max_reprojection_px, e);
  }
  result.rms_reprojection_px = std::sqrt(sum / static_cast<double>(points.size()));
  return result;
}

StatusOr<std::map<std::string, std::vector<PointCorrespondence>>> ReadPointCorrespondences(
    const std::filesystem::path& path) {
  M23_ASSIGN_OR_RETURN(const Json json, ReadJsonFile(path));
  if (!json.is_object()) return InvalidInput(path.string() + ": expected an object {view name: [correspondences]}");
  std::map<std::string, std::vector<PointCorrespondence>> views;
  for (const auto& [name, list] : json.items()) {
    if (!list.is_array()) return InvalidInput(path.string() + " view " + name + ": expected a list of correspondences");
    for (size_t i = 0; i < list.size(); ++i) {
      const std::string context = path.string() + " view " + name + " entry " + std::to_string(i);
      std::vector<double> pixel, point;
      M23_RETURN_IF_ERROR(GetJsonField(list[i], "pixel", context, &pixel));
      M23_RETURN_IF_ERROR(GetJsonField(list[i], "point", context, &point));
      if (pixel.size() != 2) return InvalidInput(context + ": 'pixel' must be [u, v]");
      if (point.size() != 3) return InvalidInput(context + ": 'point' must be [x, y, z]");
      PointCorrespondence c{{pixel[0], pixel[1]}, {point[0], point[1], point[2]}};
      if (!c.pixel.allFinite() || !c.point.allFinite()) return InvalidInput(context + ": values must be finite");
      views[name].push_back(c);
    }
  }
  return views;
}

}  // namespace m23
