// Detection of the calibration spheres (chrome mirror and white matte) in one view.
//
// Input: the per-pixel maximum and median luminance over the view's frames (ViewStatsAccumulator
// builds them one frame at a time). Candidates come from cv::HoughCircles on the log-compressed
// maximum image; each is refined to sub-pixel accuracy from gradient-maximum edge points along
// radial profiles, fitted robustly, and classified:
//  - mirror: dark in the median, a few small, very bright highlights in the maximum (they move from
//    frame to frame, so the maximum is bright over a small part of the disc only);
//  - matte: bright in the median, smooth shading, bright over most of the disc in the maximum.
//
// Perspective (docs/light-calibration.md). A sphere's outline in a pinhole image is an ellipse (a
// conic), not a circle. With intrinsics, the edge points are unprojected to unit rays, which all
// make the same angle with the ray to the sphere's centre: the cone tangent to the sphere. Fitting
// that cone (FitTangentCone) gives the centre's direction and the angular radius exactly, whatever
// the sphere's place in the image; with the physical radius R, the centre is at distance
// R / sin(angular radius). Without intrinsics (orthographic mode) the outline is a circle in pixels.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/status.h"

namespace m23 {

enum class SphereKind { kMirror, kMatte };

/// "mirror" or "matte".
const char* SphereKindName(SphereKind kind);
/// Parses "mirror" / "matte"; InvalidInput naming `field` otherwise.
StatusOr<SphereKind> ParseSphereKind(const std::string& name, const std::string& field);

/// Luminance statistics of a view's frames.
struct ViewStats {
  cv::Mat max;     ///< CV_32FC1, per-pixel maximum of the luminance (mean of the channels), full size.
  cv::Mat median;  ///< CV_32FC1, per-pixel median, full size (computed at median_downscale, resized).
  cv::Mat mean;    ///< CV_32FC1, per-pixel mean, full size.
  int frames = 0;
  int median_downscale = 1;  ///< The factor at which the median was computed.
};

/// Builds ViewStats one linear frame at a time (CV_16UC3 or CV_16UC1, or CV_32F of the same
/// channels), so a view's frames never have to be held at full size together. The median needs every
/// frame: each is kept as 16-bit luminance reduced by `median_downscale` (0: the smallest factor
/// that brings a frame to at most 2 megapixels).
class ViewStatsAccumulator {
 public:
  explicit ViewStatsAccumulator(int median_downscale = 0);
  /// InvalidInput when the frame is empty or its size or type differs from the first frame's.
  Status Add(const cv::Mat& frame);
  int frames() const { return frames_; }
  /// FailedPrecondition-like InvalidInput when no frame was added.
  StatusOr<ViewStats> Finish() const;

 private:
  int requested_downscale_ = 0;
  int downscale_ = 1;
  int frames_ = 0;
  int type_ = -1;
  cv::Size size_;
  cv::Mat max_, sum_;
  std::vector<cv::Mat> small_;  // CV_32FC1 downscaled luminance per frame
};

/// Luminance (mean of the channels) of a frame as CV_32FC1.
cv::Mat Luminance(const cv::Mat& frame);

/// A caller's knowledge of one sphere (rig config).
struct SphereHint {
  SphereKind kind = SphereKind::kMirror;
  Eigen::Vector2d center_px = Eigen::Vector2d::Zero();  ///< Approximate outline centre, px.
  double radius_px = 0;                                 ///< Approximate outline radius, px (> 0).
  /// true: take centre and radius as they are (no detection, no refinement); false: refine the
  /// edge near them (Hough is skipped for this sphere).
  bool fixed = false;
};

/// How to find the spheres. Every field has a default; Check() names a bad one.
struct SphereDetectionOptions {
  int mirror_count = 1;                   ///< Mirror spheres expected in the view (>= 0).
  int matte_count = 1;                    ///< Matte spheres expected (>= 0; mirror_count + matte_count > 0).
  double min_radius_px = 10;              ///< Smallest outline radius searched, px (> 2).
  double max_radius_px = 0;               ///< Largest, px (0: half the smaller image side; else > min_radius_px).
  std::vector<SphereHint> hints;          ///< Spheres the caller knows; they count toward the expected numbers.
  double mirror_radius_m = 0;             ///< Physical radius of the mirror spheres, m (0: unknown, directions only).
  double matte_radius_m = 0;              ///< Physical radius of the matte spheres, m (0: unknown).
  int profiles = 360;                     ///< Radial profiles sampled for the edge (>= 16).
  double edge_search_fraction = 0.15;     ///< Profiles span radius * (1 -/+ this), (0, 0.5).
  double edge_smoothing_px = 0.0;         ///< Gaussian sigma before taking gradients, px (>= 0).
  double huber_px = 0.3;                  ///< Huber threshold of the edge fits, px (> 0).
  double outlier_cutoff_px = 1.0;         ///< Minimum outlier cutoff of the edge fits, px (> 0).
  int max_hough_side_px = 640;            ///< Hough runs on the maximum image shrunk to this side at most (>= 64).
  int max_candidates = 24;                ///< Hough candidates examined at most (>= 1).
  double min_edge_inlier_fraction = 0.5;  ///< A refined candidate needs this fraction of profiles as inliers.

  Status Check() const;
};

/// One sphere found in the view.
struct DetectedSphere {
  SphereKind kind = SphereKind::kMirror;
  /// Projection of the sphere's 3D centre (perspective), or the outline circle's centre
  /// (orthographic), px. Under perspective the centre of the ellipse is NOT this point.
  Eigen::Vector2d center_px = Eigen::Vector2d::Zero();
  /// focal * tan(angular radius) (the outline radius the sphere would have on the optical axis),
  /// or the outline circle's radius (orthographic), px.
  double radius_px = 0;
  Eigen::Vector2d outline_center_px = Eigen::Vector2d::Zero();  ///< Circle fitted to the edge points, px.
  double outline_radius_px = 0;                                 ///< Its radius, px.
  bool perspective = false;                                     ///< Whether intrinsics were used.
  Eigen::Vector3d direction_in_cam = Eigen::Vector3d::UnitZ();  ///< Unit ray to the centre.
  double angular_radius_rad = 0;                                ///< Half-angle of the tangent cone (perspective only).
  double radius_m = 0;                                          ///< Physical radius (0: unknown).
  std::optional<Eigen::Vector3d> center_in_cam;                 ///< 3D centre, m (perspective with radius_m > 0).
  double residual_px = 0;  ///< RMS geometric residual of the edge fit over inliers, px.
  int edge_points = 0;     ///< Edge points found along the profiles.
  int edge_inliers = 0;    ///< Edge points kept by the robust fit.
  double confidence = 0;   ///< In [0, 1]: edge inlier fraction times classification margin.
  std::string source;      ///< "hough", "hint" or "fixed".
  /// Classification features: median luminance inside and around, fraction of the disc bright
  /// in the maximum image (> half its 99.5th percentile).
  double median_inside = 0, median_around = 0, bright_fraction = 0;

  /// The unit surface normal seen through pixel `pixel` (outward, camera frame), and in `view`
  /// the unit viewing ray; nullopt when the pixel is off the sphere. Perspective: ray-sphere
  /// intersection with the sphere scaled to unit distance; orthographic: view = +z.
  std::optional<Eigen::Vector3d> NormalAt(const Eigen::Vector2d& pixel, const CameraIntrinsics* intrinsics,
                                          Eigen::Vector3d* view = nullptr, Eigen::Vector3d* point = nullptr) const;
};

/// What sphere detection found.
struct SphereDetectionResult {
  std::vector<DetectedSphere> spheres;  ///< Mirrors first, then mattes.
  int view = 0;
  int candidates = 0;   ///< Hough candidates examined.
  std::string message;  ///< What happened, or why it failed.
  std::vector<std::string> warnings;
  double seconds = 0;

  /// True when every expected sphere was found.
  bool usable() const { return usable_; }
  bool usable_ = false;
  /// The spheres of one kind, in detection order.
  std::vector<const DetectedSphere*> OfKind(SphereKind kind) const;
};

/// Finds the spheres of one view. `intrinsics` null: orthographic mode. InvalidInput for bad
/// options or images; a result that is not usable() when a sphere is missing, its message saying
/// e.g. "no mirror sphere found in view 0: ...".
StatusOr<SphereDetectionResult> DetectSpheres(const ViewStats& stats, const CameraIntrinsics* intrinsics,
                                              const SphereDetectionOptions& options, int view = 0);

/// Refines a circle guess to the edge in `image` (CV_32FC1, e.g. ViewStats::max) and fills the
/// geometry of `sphere` (kind and radius_m as given in it). False when too few edge points fit.
bool RefineSphere(const cv::Mat& image, const Eigen::Vector2d& center_px, double radius_px,
                  const CameraIntrinsics* intrinsics, const SphereDetectionOptions& options, DetectedSphere* sphere);

}  // namespace m23
