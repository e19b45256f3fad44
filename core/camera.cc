#include "core/camera.h"

#include <cmath>
#include <opencv2/calib3d.hpp>

namespace m23 {

CameraIntrinsics CameraIntrinsics::FromFieldOfView(int width, int height, double fov_x_deg) {
  CameraIntrinsics k;
  k.width = width;
  k.height = height;
  k.fx = k.fy = 0.5 * width / std::tan(0.5 * fov_x_deg * M_PI / 180.0);
  k.cx = 0.5 * (width - 1);
  k.cy = 0.5 * (height - 1);
  return k;
}

Status CameraIntrinsics::Check() const {
  if (width <= 0) return InvalidInput("width: must be a positive number of pixels, got " + std::to_string(width));
  if (height <= 0) return InvalidInput("height: must be a positive number of pixels, got " + std::to_string(height));
  if (!(std::isfinite(fx) && fx > 0)) return InvalidInput("fx: must be a positive focal length in pixels");
  if (!(std::isfinite(fy) && fy > 0)) return InvalidInput("fy: must be a positive focal length in pixels");
  if (!std::isfinite(cx)) return InvalidInput("cx: must be finite");
  if (!std::isfinite(cy)) return InvalidInput("cy: must be finite");
  for (double d : distortion) {
    if (!std::isfinite(d)) return InvalidInput("distortion: coefficients must be finite");
  }
  return Status::Ok();
}

bool CameraIntrinsics::HasDistortion() const {
  for (double d : distortion)
    if (d != 0) return true;
  return false;
}

namespace {

cv::Matx33d CameraMatrix(const CameraIntrinsics& k) {
  return {k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1};
}

Eigen::Vector2d ProjectPinhole(const CameraIntrinsics& k, const Eigen::Vector3d& x) {
  return {k.fx * x.x() / x.z() + k.cx, k.fy * x.y() / x.z() + k.cy};
}

}  // namespace

std::vector<Eigen::Vector2d> CameraIntrinsics::ProjectMany(const std::vector<Eigen::Vector3d>& x_in_cam) const {
  std::vector<Eigen::Vector2d> pixels(x_in_cam.size());
  if (!HasDistortion()) {
    for (size_t i = 0; i < x_in_cam.size(); ++i) pixels[i] = ProjectPinhole(*this, x_in_cam[i]);
    return pixels;
  }
  std::vector<cv::Point3d> points(x_in_cam.size());
  for (size_t i = 0; i < x_in_cam.size(); ++i) points[i] = {x_in_cam[i].x(), x_in_cam[i].y(), x_in_cam[i].z()};
  std::vector<cv::Point2d> projected;
  if (!points.empty()) {
    cv::projectPoints(points, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), CameraMatrix(*this),
                      std::vector<double>(distortion.begin(), distortion.end()), projected);
  }
  for (size_t i = 0; i < projected.size(); ++i) pixels[i] = {projected[i].x, projected[i].y};
  return pixels;
}

Eigen::Vector2d CameraIntrinsics::Project(const Eigen::Vector3d& x_in_cam) const {
  // Without distortion, no vectors: the snapping's search projects a vertex for every position it tries.
  if (!HasDistortion()) return ProjectPinhole(*this, x_in_cam);
  return ProjectMany({x_in_cam})[0];
}

std::vector<Eigen::Vector3d> CameraIntrinsics::PixelRays() const {
  std::vector<Eigen::Vector3d> rays(static_cast<size_t>(width) * height);
  if (!HasDistortion()) {
    for (int v = 0; v < height; ++v)
      for (int u = 0; u < width; ++u) rays[static_cast<size_t>(v) * width + u] = {(u - cx) / fx, (v - cy) / fy, 1.0};
    return rays;
  }
  std::vector<cv::Point2d> pixels;
  pixels.reserve(rays.size());
  for (int v = 0; v < height; ++v)
    for (int u = 0; u < width; ++u) pixels.emplace_back(u, v);
  std::vector<cv::Point2d> normalized;
  cv::undistortPoints(pixels, normalized, CameraMatrix(*this),
                      std::vector<double>(distortion.begin(), distortion.end()));
  for (size_t i = 0; i < rays.size(); ++i) rays[i] = {normalized[i].x, normalized[i].y, 1.0};
  return rays;
}

Eigen::Vector3d CameraIntrinsics::Unproject(const Eigen::Vector2d& pixel) const {
  if (!HasDistortion()) return {(pixel.x() - cx) / fx, (pixel.y() - cy) / fy, 1.0};
  std::vector<cv::Point2d> in = {{pixel.x(), pixel.y()}}, out;
  cv::undistortPoints(in, out, CameraMatrix(*this), std::vector<double>(distortion.begin(), distortion.end()));
  return {out[0].x, out[0].y, 1.0};
}

CameraIntrinsics CameraIntrinsics::Scaled(double factor) const {
  CameraIntrinsics k = *this;
  k.width = static_cast<int>(std::lround(width * factor));
  k.height = static_cast<int>(std::lround(height * factor));
  k.fx = fx * factor;
  k.fy = fy * factor;
  // Pixel centres at integers: the continuous coordinate of a centre scales around -0.5.
  k.cx = (cx + 0.5) * factor - 0.5;
  k.cy = (cy + 0.5) * factor - 0.5;
  return k;
}

Json CameraIntrinsicsToJson(const CameraIntrinsics& k) {
  return {{"model", "opencv_pinhole"},
          {"width", k.width},
          {"height", k.height},
          {"fx", k.fx},
          {"fy", k.fy},
          {"cx", k.cx},
          {"cy", k.cy},
          {"distortion", k.distortion}};
}

StatusOr<CameraIntrinsics> CameraIntrinsicsFromJson(const Json& json, const std::string& context) {
  CameraIntrinsics k;
  M23_RETURN_IF_ERROR(GetJsonField(json, "width", context, &k.width));
  M23_RETURN_IF_ERROR(GetJsonField(json, "height", context, &k.height));
  M23_RETURN_IF_ERROR(GetJsonField(json, "fx", context, &k.fx));
  M23_RETURN_IF_ERROR(GetJsonField(json, "fy", context, &k.fy));
  M23_RETURN_IF_ERROR(GetJsonField(json, "cx", context, &k.cx));
  M23_RETURN_IF_ERROR(GetJsonField(json, "cy", context, &k.cy));
  if (json.contains("distortion")) {
    std::vector<double> d;
    M23_RETURN_IF_ERROR(GetJsonField(json, "distortion", context, &d));
    if (d.size() != 5) return InvalidInput(context + ": 'distortion' must hold 5 numbers (k1, k2, p1, p2, k3)");
    std::copy(d.begin(), d.end(), k.distortion.begin());
  }
  M23_RETURN_IF_ERROR(k.Check().WithContext(context));
  return k;
}

}  // namespace m23
