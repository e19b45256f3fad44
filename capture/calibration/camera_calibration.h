// Camera intrinsics from chessboard images (Zhang 2000, "A flexible new technique for camera
// calibration", IEEE PAMI 22(11), as implemented by OpenCV's calibrateCamera).
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/status.h"

namespace m23 {

/// How to calibrate. Check() names a bad field.
struct CameraCalibrationOptions {
  bool fix_aspect_ratio = false;  ///< Constrain fx = fy.
  bool zero_tangential = true;    ///< Fix p1 = p2 = 0.
  bool fix_k3 = true;             ///< Fix k3 = 0 (k1, k2 free).
  int corner_window_px = 5;       ///< cornerSubPix half window, px (>= 2).
  int min_images = 3;             ///< Images with a found board needed (>= 3).

  Status Check() const;
};

/// What the calibration found.
struct CameraCalibrationResult {
  CameraIntrinsics intrinsics;
  double rms_reprojection_px = 0;    ///< RMS reprojection error over every corner, px.
  int images_used = 0;               ///< Images whose board was found.
  std::vector<int> images_rejected;  ///< Indices of images where the board was not found.
  std::string message;

  bool usable() const { return usable_; }
  bool usable_ = false;
};

/// Finds the inner corners (pattern_cols x pattern_rows, OpenCV's patternSize) in each 8-bit or
/// 16-bit image (grey or B, G, R), refines them with cornerSubPix and runs cv::calibrateCamera with
/// squares of `square_size_m`. InvalidInput for bad arguments or mixed image sizes; a result that is
/// not usable() when fewer than min_images boards were found.
StatusOr<CameraCalibrationResult> CalibrateCameraFromChessboards(const std::vector<cv::Mat>& images, int pattern_cols,
                                                                 int pattern_rows, double square_size_m,
                                                                 const CameraCalibrationOptions& options = {});

}  // namespace m23
