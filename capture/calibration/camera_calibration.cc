#include "capture/calibration/camera_calibration.h"

#include <cstdio>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

namespace m23 {

Status CameraCalibrationOptions::Check() const {
  if (corner_window_px < 2) return InvalidInput("CameraCalibrationOptions.corner_window_px must be >= 2");
  if (min_images < 3) return InvalidInput("CameraCalibrationOptions.min_images must be >= 3");
  return Status::Ok();
}

StatusOr<CameraCalibrationResult> CalibrateCameraFromChessboards(const std::vector<cv::Mat>& images, int pattern_cols,
                                                                 int pattern_rows, double square_size_m,
                                                                 const CameraCalibrationOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  if (pattern_cols < 3 || pattern_rows < 3) {
    return InvalidInput("chessboard calibration: pattern must have at least 3 x 3 inner corners, got " +
                        std::to_string(pattern_cols) + " x " + std::to_string(pattern_rows));
  }
  if (!(square_size_m > 0)) return InvalidInput("chessboard calibration: square size must be > 0");
  if (images.empty()) return InvalidInput("chessboard calibration: no images");
  const cv::Size pattern(pattern_cols, pattern_rows);
  std::vector<cv::Point3f> board;
  for (int r = 0; r < pattern_rows; ++r) {
    for (int c = 0; c < pattern_cols; ++c) board.emplace_back(c * square_size_m, r * square_size_m, 0.0f);
  }
  CameraCalibrationResult result;
  std::vector<std::vector<cv::Point3f>> object_points;
  std::vector<std::vector<cv::Point2f>> image_points;
  const cv::Size size = images[0].size();
  for (size_t i = 0; i < images.size(); ++i) {
    const cv::Mat& image = images[i];
    if (image.empty() || image.size() != size) {
      return InvalidInput("chessboard calibration: image " + std::to_string(i) + " is empty or not " +
                          std::to_string(size.width) + "x" + std::to_string(size.height));
    }
    cv::Mat grey = image;
    if (grey.channels() == 3) cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
    if (grey.depth() == CV_16U) grey.convertTo(grey, CV_8U, 1.0 / 257);
    if (grey.type() != CV_8UC1) {
      return InvalidInput("chessboard calibration: image " + std::to_string(i) + " must be 8- or 16-bit");
    }
    std::vector<cv::Point2f> corners;
    if (!cv::findChessboardCorners(grey, pattern, corners,
                                   cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE)) {
      result.images_rejected.push_back(static_cast<int>(i));
      continue;
    }
    cv::cornerSubPix(grey, corners, cv::Size(options.corner_window_px, options.corner_window_px), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-4));
    image_points.push_back(corners);
    object_points.push_back(board);
  }
  result.images_used = static_cast<int>(image_points.size());
  if (result.images_used < options.min_images) {
    result.message = "chessboard found in " + std::to_string(result.images_used) + " of " +
                     std::to_string(images.size()) + " images (need " + std::to_string(options.min_images) + ")";
    return result;
  }
  int flags = 0;
  if (options.fix_aspect_ratio) flags |= cv::CALIB_FIX_ASPECT_RATIO;
  if (options.zero_tangential) flags |= cv::CALIB_ZERO_TANGENT_DIST;
  if (options.fix_k3) flags |= cv::CALIB_FIX_K3;
  cv::Mat k = cv::Mat::eye(3, 3, CV_64F), dist = cv::Mat::zeros(5, 1, CV_64F);
  std::vector<cv::Mat> rvecs, tvecs;
  result.rms_reprojection_px = cv::calibrateCamera(object_points, image_points, size, k, dist, rvecs, tvecs, flags);
  CameraIntrinsics& in = result.intrinsics;
  in.width = size.width;
  in.height = size.height;
  in.fx = k.at<double>(0, 0);
  in.fy = k.at<double>(1, 1);
  in.cx = k.at<double>(0, 2);
  in.cy = k.at<double>(1, 2);
  for (int j = 0; j < 5; ++j) in.distortion[j] = dist.at<double>(j);
  const Status check = in.Check();
  if (!check.ok()) {
    result.message = "calibration gave invalid intrinsics: " + check.message();
    return result;
  }
  char buffer[200];
  std::snprintf(buffer, sizeof(buffer), "%d of %zu images, fx %.2f fy %.2f cx %.2f cy %.2f, rms %.3f px",
                result.images_used, images.size(), in.fx, in.fy, in.cx, in.cy, result.rms_reprojection_px);
  result.message = buffer;
  result.usable_ = true;
  return result;
}

}  // namespace m23
