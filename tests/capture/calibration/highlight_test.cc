// FindHighlight on synthetic highlights of known centre: a Gaussian spot (sigma 1.2 px) on a mirror
// disc, unclipped, clipped in one pixel, and clipped over a plateau.
#include <gtest/gtest.h>

#include <cmath>

#include "capture/calibration/light_calibration.h"

namespace m23 {
namespace {

const Eigen::Vector2d kCentre(50.3, 40.7);  // the spot's true centre, px

// A 100 x 100 frame: a disc's background of 100 counts and a Gaussian spot of peak `amplitude`
// (before clipping at 65535) at kCentre, the same in all three channels.
cv::Mat Spot(double amplitude) {
  cv::Mat frame(100, 100, CV_16UC3);
  for (int y = 0; y < frame.rows; ++y) {
    for (int x = 0; x < frame.cols; ++x) {
      const double d2 = std::pow(x - kCentre.x(), 2) + std::pow(y - kCentre.y(), 2);
      const auto v = cv::saturate_cast<uint16_t>(100 + amplitude * std::exp(-d2 / (2 * 1.2 * 1.2)));
      frame.at<cv::Vec3w>(y, x) = cv::Vec3w(v, v, v);
    }
  }
  return frame;
}

DetectedSphere Mirror() {
  DetectedSphere sphere;
  sphere.kind = SphereKind::kMirror;
  sphere.center_px = sphere.outline_center_px = Eigen::Vector2d(50, 50);
  sphere.radius_px = sphere.outline_radius_px = 40;
  return sphere;
}

TEST(FindHighlight, UnclippedSpotIsItsWeightedCentroid) {
  const Highlight h = FindHighlight(Spot(30000), cv::Mat(), Mirror(), HighlightOptions());
  ASSERT_TRUE(h.found) << h.message;
  EXPECT_FALSE(h.saturated);
  EXPECT_EQ(h.clipped_pixels, 0);
  EXPECT_LT((h.pixel - kCentre).norm(), 0.05) << h.pixel.transpose();
}

// One pixel of about eleven at the clip level (as the brightest LEDs in a highlight frame): the
// weighted centroid stays near the centre; the clipped pixel alone is 0.42 px off.
TEST(FindHighlight, OneClippedPixelKeepsTheWeightedCentroid) {
  const Highlight h = FindHighlight(Spot(72000), cv::Mat(), Mirror(), HighlightOptions());
  ASSERT_TRUE(h.found) << h.message;
  EXPECT_EQ(h.clipped_pixels, 1);
  EXPECT_FALSE(h.saturated);
  EXPECT_GE(h.pixels, 8);
  EXPECT_LT((h.pixel - kCentre).norm(), 0.1) << h.pixel.transpose();
  EXPECT_GT((Eigen::Vector2d(50, 41) - kCentre).norm(), 0.4);
}

// A plateau (a quarter of the blob or more clipped): its unweighted centroid.
TEST(FindHighlight, ClippedPlateauIsTakenAsAUnit) {
  const Highlight h = FindHighlight(Spot(400000), cv::Mat(), Mirror(), HighlightOptions());
  ASSERT_TRUE(h.found) << h.message;
  EXPECT_TRUE(h.saturated);
  EXPECT_EQ(h.pixels, h.clipped_pixels);
  EXPECT_GE(h.clipped_pixels, 12);
  EXPECT_LT((h.pixel - kCentre).norm(), 0.25) << h.pixel.transpose();
}

}  // namespace
}  // namespace m23
