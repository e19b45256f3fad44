// Camera calibration on chessboards rendered through known intrinsics and poses.
#include "capture/calibration/camera_calibration.h"

#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

namespace m23 {
namespace {

constexpr int kCols = 9, kRows = 6;  // inner corners
constexpr double kSquare = 0.025;    // m
constexpr int kTexelsPerSquare = 40;

// The board texture: (kCols + 1) x (kRows + 1) squares and a white margin of one square.
cv::Mat BoardTexture() {
  const int w = (kCols + 3) * kTexelsPerSquare, h = (kRows + 3) * kTexelsPerSquare;
  cv::Mat texture(h, w, CV_8U, cv::Scalar(255));
  for (int r = 0; r < kRows + 1; ++r) {
    for (int c = 0; c < kCols + 1; ++c) {
      if ((r + c) % 2 == 0) {
        texture(cv::Rect((c + 1) * kTexelsPerSquare, (r + 1) * kTexelsPerSquare, kTexelsPerSquare, kTexelsPerSquare))
            .setTo(0);
      }
    }
  }
  return texture;
}

// The board seen by camera k at pose (rvec, tvec): texel (u, v) is the board point
// ((u / t - 2) * s, (v / t - 2) * s, 0) so that inner corner (0, 0) is the board origin. Rendered at
// 4x and shrunk (area average) for anti-aliasing.
cv::Mat Render(const cv::Mat& texture, const cv::Matx33d& k, const cv::Vec3d& rvec, const cv::Vec3d& tvec,
               cv::Size size) {
  cv::Matx33d r;
  cv::Rodrigues(rvec, r);
  const double s = kSquare / kTexelsPerSquare;
  const cv::Matx33d board_from_texel(s, 0, -2 * kSquare, 0, s, -2 * kSquare, 0, 0, 1);
  const cv::Matx33d plane(r(0, 0), r(0, 1), tvec[0], r(1, 0), r(1, 1), tvec[1], r(2, 0), r(2, 1), tvec[2]);
  const int up = 4;
  const cv::Matx33d upscale(up, 0, (up - 1) / 2.0, 0, up, (up - 1) / 2.0, 0, 0, 1);
  const cv::Matx33d h = upscale * k * plane * board_from_texel;
  cv::Mat big, out;
  cv::warpPerspective(texture, big, cv::Mat(h), size * up, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(128));
  cv::resize(big, out, size, 0, 0, cv::INTER_AREA);
  return out;
}

TEST(CameraCalibration, RecoversFocalFromRenderedChessboards) {
  const cv::Size size(800, 600);
  const double fx = 900, fy = 900, cx = 402.5, cy = 297.0;
  const cv::Matx33d k(fx, 0, cx, 0, fy, cy, 0, 0, 1);
  const cv::Mat texture = BoardTexture();
  std::vector<cv::Mat> images;
  const double board_cx = 0.5 * (kCols - 1) * kSquare, board_cy = 0.5 * (kRows - 1) * kSquare;
  for (int i = 0; i < 10; ++i) {
    const double ax = 0.45 * std::sin(1.3 * i), ay = 0.45 * std::cos(0.9 * i + 0.4), az = 0.2 * std::sin(2.1 * i);
    const cv::Vec3d rvec(ax, ay, az);
    cv::Matx33d r;
    cv::Rodrigues(rvec, r);
    // Board centre about 0.45 m in front of the camera, moved around the image.
    const cv::Vec3d centre(0.04 * std::cos(i), 0.03 * std::sin(1.7 * i), 0.42 + 0.03 * (i % 3));
    const cv::Vec3d tvec = centre - r * cv::Vec3d(board_cx, board_cy, 0);
    images.push_back(Render(texture, k, rvec, tvec, size));
  }
  images.push_back(cv::Mat(size, CV_8U, cv::Scalar(90)));  // no board
  auto result = CalibrateCameraFromChessboards(images, kCols, kRows, kSquare);
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  ASSERT_TRUE(result->usable()) << result->message;
  const CameraIntrinsics& in = result->intrinsics;
  std::printf("measured chessboard calibration: %s; fx error %.3f%%, fy error %.3f%%\n", result->message.c_str(),
              100 * (in.fx - fx) / fx, 100 * (in.fy - fy) / fy);
  EXPECT_EQ(result->images_used, 10);
  ASSERT_EQ(result->images_rejected.size(), 1u);
  EXPECT_EQ(result->images_rejected[0], 10);
  EXPECT_NEAR(in.fx, fx, 0.005 * fx);
  EXPECT_NEAR(in.fy, fy, 0.005 * fy);
  EXPECT_NEAR(in.cx, cx, 3.0);
  EXPECT_NEAR(in.cy, cy, 3.0);
  EXPECT_LT(result->rms_reprojection_px, 0.3);
}

TEST(CameraCalibration, TooFewBoardsIsNotUsable) {
  std::vector<cv::Mat> images(3, cv::Mat(100, 100, CV_8U, cv::Scalar(0)));
  auto result = CalibrateCameraFromChessboards(images, kCols, kRows, kSquare);
  ASSERT_TRUE(result.ok());
  EXPECT_FALSE(result->usable());
  EXPECT_NE(result->message.find("0 of 3"), std::string::npos) << result->message;
  EXPECT_FALSE(CalibrateCameraFromChessboards(images, 2, 6, kSquare).ok());
  EXPECT_FALSE(CalibrateCameraFromChessboards(images, kCols, kRows, 0).ok());
}

}  // namespace
}  // namespace m23
