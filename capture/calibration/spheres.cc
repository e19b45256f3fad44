#include "capture/calibration/spheres.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <optional>

#include "capture/calibration/internal/sphere_fit.h"
#include "core/logging.h"

namespace m23 {
namespace {

std::shared_ptr<spdlog::logger> Log() {
  return GetLogger("calibration");
}

// Bilinear sample of a CV_32FC1 image; false outside.
bool Sample(const cv::Mat& image, double x, double y, double* value) {
  if (!(x >= 0 && y >= 0 && x <= image.cols - 1 && y <= image.rows - 1)) return false;
  const int x0 = std::min(static_cast<int>(x), image.cols - 2), y0 = std::min(static_cast<int>(y), image.rows - 2);
  const double fx = x - x0, fy = y - y0;
  const float* r0 = image.ptr<float>(y0);
  const float* r1 = image.ptr<float>(y0 + 1);
  *value = (1 - fy) * ((1 - fx) * r0[x0] + fx * r0[x0 + 1]) + fy * ((1 - fx) * r1[x0] + fx * r1[x0 + 1]);
  return true;
}

double Percentile(std::vector<float> values, double fraction) {
  if (values.empty()) return 0;
  const size_t k = std::min(values.size() - 1, static_cast<size_t>(fraction * (values.size() - 1) + 0.5));
  std::nth_element(values.begin(), values.begin() + k, values.end());
  return values[k];
}

// Pixels of `image` whose centres lie at radius in [inner, outer) * radius about center.
std::vector<float> Annulus(const cv::Mat& image, const Eigen::Vector2d& center, double radius, double inner,
                           double outer) {
  std::vector<float> values;
  const double r_out = outer * radius, r_in = inner * radius;
  const int x0 = std::max(0, static_cast<int>(std::floor(center.x() - r_out)));
  const int x1 = std::min(image.cols - 1, static_cast<int>(std::ceil(center.x() + r_out)));
  const int y0 = std::max(0, static_cast<int>(std::floor(center.y() - r_out)));
  const int y1 = std::min(image.rows - 1, static_cast<int>(std::ceil(center.y() + r_out)));
  for (int y = y0; y <= y1; ++y) {
    const float* row = image.ptr<float>(y);
    for (int x = x0; x <= x1; ++x) {
      const double d = std::hypot(x - center.x(), y - center.y());
      if (d >= r_in && d < r_out) values.push_back(row[x]);
    }
  }
  return values;
}

// Edge points along `profiles` radial profiles about (center, radius), searched in
// radius * (1 -/+ search): the sub-pixel maximum of the radial gradient (parabola through the
// three samples about the largest), with the polarity most profiles agree on.
std::vector<Eigen::Vector2d> RadialEdgePoints(const cv::Mat& gx, const cv::Mat& gy, const Eigen::Vector2d& center,
                                              double radius, double search, int profiles) {
  const double step = 0.25;
  const double r0 = radius * (1 - search), r1 = radius * (1 + search);
  const int samples = static_cast<int>((r1 - r0) / step) + 1;
  std::vector<std::vector<double>> g(profiles, std::vector<double>(samples, 0.0));
  std::vector<bool> valid(profiles, true);
  double polarity = 0;
  for (int k = 0; k < profiles; ++k) {
    const double theta = 2 * M_PI * k / profiles;
    const double ex = std::cos(theta), ey = std::sin(theta);
    double best = 0;
    for (int s = 0; s < samples && valid[k]; ++s) {
      const double r = r0 + s * step;
      double vx, vy;
      if (!Sample(gx, center.x() + r * ex, center.y() + r * ey, &vx) ||
          !Sample(gy, center.x() + r * ex, center.y() + r * ey, &vy)) {
        valid[k] = false;
        break;
      }
      g[k][s] = vx * ex + vy * ey;
      if (std::abs(g[k][s]) > std::abs(best)) best = g[k][s];
    }
    if (valid[k]) polarity += best;
  }
  const double sign = polarity < 0 ? -1.0 : 1.0;
  std::vector<double> strengths;
  std::vector<Eigen::Vector2d> points;
  for (int k = 0; k < profiles; ++k) {
    if (!valid[k]) continue;
    int best = 0;
    for (int s = 1; s < samples; ++s) {
      if (sign * g[k][s] > sign * g[k][best]) best = s;
    }
    if (best == 0 || best == samples - 1 || !(sign * g[k][best] > 0)) continue;
    const double a = sign * g[k][best - 1], b = sign * g[k][best], c = sign * g[k][best + 1];
    const double denom = a - 2 * b + c;
    const double offset = denom < 0 ? 0.5 * (a - c) / denom : 0.0;
    const double r = r0 + (best + offset) * step;
    const double theta = 2 * M_PI * k / profiles;
    points.emplace_back(center.x() + r * std::cos(theta), center.y() + r * std::sin(theta));
    strengths.push_back(b);
  }
  // Weak maxima are noise, not the outline: keep those above a quarter of the median strength.
  std::vector<double> sorted = strengths;
  if (sorted.empty()) return points;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  const double floor = 0.25 * sorted[sorted.size() / 2];
  std::vector<Eigen::Vector2d> kept;
  for (size_t i = 0; i < points.size(); ++i) {
    if (strengths[i] >= floor) kept.push_back(points[i]);
  }
  return kept;
}

// Fills the perspective geometry from unit rays through outline points.
bool FitCone(const std::vector<Eigen::Vector2d>& points, const CameraIntrinsics& intrinsics,
             const SphereDetectionOptions& options, DetectedSphere* sphere) {
  std::vector<Eigen::Vector3d> rays;
  rays.reserve(points.size());
  for (const auto& p : points) rays.push_back(intrinsics.Unproject(p).normalized());
  RobustFitOptions robust;
  robust.huber_scale = options.huber_px / intrinsics.fx;
  robust.cutoff_min = options.outlier_cutoff_px / intrinsics.fx;
  const ConeFit cone = FitTangentCone(rays, robust);
  if (!cone.ok) return false;
  sphere->perspective = true;
  sphere->direction_in_cam = cone.axis;
  sphere->angular_radius_rad = cone.half_angle_rad;
  sphere->center_px = intrinsics.Project(cone.axis);
  sphere->radius_px = intrinsics.fx * std::tan(cone.half_angle_rad);
  sphere->residual_px = cone.rms_residual_rad * intrinsics.fx;
  sphere->edge_inliers = cone.inliers;
  if (sphere->radius_m > 0) {
    sphere->center_in_cam = cone.axis * (sphere->radius_m / std::sin(cone.half_angle_rad));
  }
  return true;
}

void FillOrthographic(const CircleFit& circle, DetectedSphere* sphere) {
  sphere->perspective = false;
  sphere->center_px = circle.center;
  sphere->radius_px = circle.radius;
  sphere->direction_in_cam = Eigen::Vector3d::UnitZ();
  sphere->angular_radius_rad = 0;
  sphere->residual_px = circle.rms_residual;
  sphere->edge_inliers = circle.inliers;
}

// Median inside, median around, and the bright fraction of the maximum image.
void Classify(const ViewStats& stats, DetectedSphere* sphere) {
  const Eigen::Vector2d c = sphere->outline_center_px;
  const double r = sphere->outline_radius_px;
  sphere->median_inside = Percentile(Annulus(stats.median, c, r, 0, 0.9), 0.5);
  sphere->median_around = Percentile(Annulus(stats.median, c, r, 1.2, 1.6), 0.5);
  const std::vector<float> max_inside = Annulus(stats.max, c, r, 0, 0.9);
  const double peak = Percentile(max_inside, 0.995);
  int bright = 0;
  for (float v : max_inside) bright += v > 0.5 * peak ? 1 : 0;
  sphere->bright_fraction = max_inside.empty() ? 0 : static_cast<double>(bright) / max_inside.size();
}

// Scores in [0, 1] for being a mirror and a matte sphere (docs/light-calibration.md).
double MirrorScore(const DetectedSphere& s) {
  // Dark in the median (it shows the room, not the lights): a disc brighter in the median than
  // around it is a lit object, and scores half (found on the UW chrome photographs, where such a
  // circle beside the ball had more edge points than the ball).
  const double dark = std::clamp(1.0 - s.bright_fraction / 0.25, 0.0, 1.0);
  return s.median_inside <= s.median_around ? dark : 0.5 * dark;
}
double MatteScore(const DetectedSphere& s) {
  const double bright = std::clamp((s.bright_fraction - 0.25) / 0.25, 0.0, 1.0);
  return s.median_inside > s.median_around ? bright : 0.5 * bright;
}

}  // namespace

const char* SphereKindName(SphereKind kind) {
  return kind == SphereKind::kMirror ? "mirror" : "matte";
}

StatusOr<SphereKind> ParseSphereKind(const std::string& name, const std::string& field) {
  if (name == "mirror") return SphereKind::kMirror;
  if (name == "matte") return SphereKind::kMatte;
  return InvalidInput(field + ": expected \"mirror\" or \"matte\", got \"" + name + "\"");
}

cv::Mat Luminance(const cv::Mat& frame) {
  cv::Mat f;
  frame.convertTo(f, CV_32F);
  if (f.channels() == 1) return f;
  cv::Mat lum;
  const float third = 1.0f / f.channels();
  cv::transform(f, lum, cv::Matx<float, 1, 3>(third, third, third));
  return lum;
}

ViewStatsAccumulator::ViewStatsAccumulator(int median_downscale) : requested_downscale_(median_downscale) {}

Status ViewStatsAccumulator::Add(const cv::Mat& frame) {
  if (frame.empty()) return InvalidInput("view statistics: frame " + std::to_string(frames_) + " is empty");
  if (frame.channels() != 1 && frame.channels() != 3) {
    return InvalidInput("view statistics: frame " + std::to_string(frames_) + " has " +
                        std::to_string(frame.channels()) + " channels (expected 1 or 3)");
  }
  if (frames_ == 0) {
    size_ = frame.size();
    type_ = frame.type();
    downscale_ = requested_downscale_ > 0 ? requested_downscale_
                                          : std::max(1, static_cast<int>(std::ceil(std::sqrt(frame.total() / 2.0e6))));
  } else if (frame.size() != size_ || frame.type() != type_) {
    return InvalidInput("view statistics: frame " + std::to_string(frames_) + " is " + std::to_string(frame.cols) +
                        "x" + std::to_string(frame.rows) + " type " + std::to_string(frame.type()) + ", frame 0 was " +
                        std::to_string(size_.width) + "x" + std::to_string(size_.height) + " type " +
                        std::to_string(type_));
  }
  const cv::Mat lum = Luminance(frame);
  if (frames_ == 0) {
    max_ = lum.clone();
    sum_ = lum.clone();
  } else {
    cv::max(max_, lum, max_);
    sum_ += lum;
  }
  cv::Mat small;
  if (downscale_ > 1) {
    cv::resize(lum, small, cv::Size(size_.width / downscale_, size_.height / downscale_), 0, 0, cv::INTER_AREA);
  } else {
    small = lum;
  }
  small_.push_back(small);
  ++frames_;
  return Status::Ok();
}

StatusOr<ViewStats> ViewStatsAccumulator::Finish() const {
  if (frames_ == 0) return InvalidInput("view statistics: no frame was added");
  ViewStats stats;
  stats.frames = frames_;
  stats.median_downscale = downscale_;
  stats.max = max_.clone();
  stats.mean = sum_ / frames_;
  const cv::Size small_size = small_[0].size();
  cv::Mat median(small_size, CV_32F);
  std::vector<float> values(frames_);
  const size_t mid = frames_ / 2;
  for (int y = 0; y < small_size.height; ++y) {
    for (int x = 0; x < small_size.width; ++x) {
      for (int i = 0; i < frames_; ++i) values[i] = small_[i].at<float>(y, x);
      std::nth_element(values.begin(), values.begin() + mid, values.end());
      float m = values[mid];
      if (frames_ % 2 == 0) m = 0.5f * (m + *std::max_element(values.begin(), values.begin() + mid));
      median.at<float>(y, x) = m;
    }
  }
  if (small_size != size_) {
    cv::resize(median, stats.median, size_, 0, 0, cv::INTER_LINEAR);
  } else {
    stats.median = median;
  }
  return stats;
}

Status SphereDetectionOptions::Check() const {
  if (mirror_count < 0) return InvalidInput("SphereDetectionOptions.mirror_count must be >= 0");
  if (matte_count < 0) return InvalidInput("SphereDetectionOptions.matte_count must be >= 0");
  if (mirror_count + matte_count == 0) {
    return InvalidInput("SphereDetectionOptions.mirror_count + matte_count must be > 0");
  }
  if (!(min_radius_px > 2)) return InvalidInput("SphereDetectionOptions.min_radius_px must be > 2");
  if (!(max_radius_px == 0 || max_radius_px > min_radius_px)) {
    return InvalidInput("SphereDetectionOptions.max_radius_px must be 0 or > min_radius_px");
  }
  for (size_t i = 0; i < hints.size(); ++i) {
    if (!(hints[i].radius_px > 0) || !hints[i].center_px.allFinite()) {
      return InvalidInput("SphereDetectionOptions.hints[" + std::to_string(i) +
                          "]: radius_px must be > 0 and center_px finite");
    }
  }
  if (!(mirror_radius_m >= 0)) return InvalidInput("SphereDetectionOptions.mirror_radius_m must be >= 0");
  if (!(matte_radius_m >= 0)) return InvalidInput("SphereDetectionOptions.matte_radius_m must be >= 0");
  if (profiles < 16) return InvalidInput("SphereDetectionOptions.profiles must be >= 16");
  if (!(edge_search_fraction > 0 && edge_search_fraction < 0.5)) {
    return InvalidInput("SphereDetectionOptions.edge_search_fraction must be in (0, 0.5)");
  }
  if (!(edge_smoothing_px >= 0)) return InvalidInput("SphereDetectionOptions.edge_smoothing_px must be >= 0");
  if (!(huber_px > 0)) return InvalidInput("SphereDetectionOptions.huber_px must be > 0");
  if (!(outlier_cutoff_px > 0)) return InvalidInput("SphereDetectionOptions.outlier_cutoff_px must be > 0");
  if (max_hough_side_px < 64) return InvalidInput("SphereDetectionOptions.max_hough_side_px must be >= 64");
  if (max_candidates < 1) return InvalidInput("SphereDetectionOptions.max_candidates must be >= 1");
  if (!(min_edge_inlier_fraction > 0 && min_edge_inlier_fraction <= 1)) {
    return InvalidInput("SphereDetectionOptions.min_edge_inlier_fraction must be in (0, 1]");
  }
  return Status::Ok();
}

std::optional<Eigen::Vector3d> DetectedSphere::NormalAt(const Eigen::Vector2d& pixel,
                                                        const CameraIntrinsics* intrinsics, Eigen::Vector3d* view,
                                                        Eigen::Vector3d* point) const {
  if (perspective && intrinsics) {
    // The sphere scaled to unit distance: centre = direction, radius = sin(angular radius).
    const Eigen::Vector3d ray = intrinsics->Unproject(pixel).normalized();
    const double rho = std::sin(angular_radius_rad);
    const std::optional<double> t = IntersectRaySphere(ray, direction_in_cam, rho);
    if (!t) return std::nullopt;
    const Eigen::Vector3d x = *t * ray;
    if (view) *view = ray;
    if (point) *point = center_in_cam ? Eigen::Vector3d(x * center_in_cam->norm()) : x;
    return ((x - direction_in_cam) / rho).normalized();
  }
  const double u = (pixel.x() - center_px.x()) / radius_px, v = (pixel.y() - center_px.y()) / radius_px;
  const double q = u * u + v * v;
  if (q > 1) return std::nullopt;
  if (view) *view = Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d n(u, v, -std::sqrt(1 - q));
  if (point) *point = n;
  return n;
}

std::vector<const DetectedSphere*> SphereDetectionResult::OfKind(SphereKind kind) const {
  std::vector<const DetectedSphere*> out;
  for (const auto& s : spheres) {
    if (s.kind == kind) out.push_back(&s);
  }
  return out;
}

bool RefineSphere(const cv::Mat& image, const Eigen::Vector2d& center_px, double radius_px,
                  const CameraIntrinsics* intrinsics, const SphereDetectionOptions& options, DetectedSphere* sphere) {
  // The search region, clipped at the 98th percentile of its values so that the highlights of a
  // mirror sphere (a monotone clip leaves a step edge where it is) do not win the gradient maxima.
  const double reach = radius_px * (1 + options.edge_search_fraction) + 4 * options.edge_smoothing_px + 3;
  const cv::Rect roi =
      cv::Rect(static_cast<int>(std::floor(center_px.x() - reach)), static_cast<int>(std::floor(center_px.y() - reach)),
               static_cast<int>(2 * reach) + 2, static_cast<int>(2 * reach) + 2) &
      cv::Rect(0, 0, image.cols, image.rows);
  if (roi.width < 8 || roi.height < 8) return false;
  const Eigen::Vector2d offset(roi.x, roi.y);
  cv::Mat region = image(roi).clone();
  std::vector<float> ring = Annulus(region, center_px - offset, radius_px, 1 - options.edge_search_fraction,
                                    1 + options.edge_search_fraction);
  const double clip = Percentile(ring, 0.98);
  if (clip > 0) cv::min(region, clip, region);
  if (options.edge_smoothing_px > 0) cv::GaussianBlur(region, region, cv::Size(), options.edge_smoothing_px);
  cv::Mat gx, gy;
  cv::Sobel(region, gx, CV_32F, 1, 0, 3, 1.0 / 8);
  cv::Sobel(region, gy, CV_32F, 0, 1, 3, 1.0 / 8);

  RobustFitOptions robust;
  robust.huber_scale = options.huber_px;
  robust.cutoff_min = options.outlier_cutoff_px;
  Eigen::Vector2d c = center_px - offset;
  double r = radius_px;
  double search = options.edge_search_fraction;
  std::vector<Eigen::Vector2d> points;
  CircleFit circle;
  for (int pass = 0; pass < 3; ++pass) {
    points = RadialEdgePoints(gx, gy, c, r, search, options.profiles);
    circle = FitCircle(points, robust);
    if (!circle.ok) return false;
    c = circle.center;
    r = circle.radius;
    search = std::min(options.edge_search_fraction, std::max(0.05, 4.0 / r));
  }
  for (auto& p : points) p += offset;
  sphere->outline_center_px = circle.center + offset;
  sphere->outline_radius_px = circle.radius;
  sphere->edge_points = static_cast<int>(points.size());
  if (circle.inliers < options.min_edge_inlier_fraction * options.profiles) return false;
  if (intrinsics) {
    std::vector<Eigen::Vector2d> inliers;
    for (size_t i = 0; i < points.size(); ++i) {
      if (circle.inlier_mask[i]) inliers.push_back(points[i]);
    }
    if (!FitCone(inliers, *intrinsics, options, sphere)) return false;
  } else {
    CircleFit shifted = circle;
    shifted.center += offset;
    FillOrthographic(shifted, sphere);
  }
  return true;
}

namespace {

Status CheckDetectionInputs(const ViewStats& stats, const CameraIntrinsics* intrinsics) {
  if (stats.max.empty() || stats.max.type() != CV_32FC1 || stats.median.size() != stats.max.size()) {
    return InvalidInput("DetectSpheres: view statistics must hold CV_32FC1 max and median images of one size");
  }
  if (intrinsics) {
    M23_RETURN_IF_ERROR(intrinsics->Check());
    if (intrinsics->width != stats.max.cols || intrinsics->height != stats.max.rows) {
      return InvalidInput("DetectSpheres: intrinsics are " + std::to_string(intrinsics->width) + "x" +
                          std::to_string(intrinsics->height) + " but the images " + std::to_string(stats.max.cols) +
                          "x" + std::to_string(stats.max.rows));
    }
  }
  return Status::Ok();
}

double PhysicalRadius(const SphereDetectionOptions& options, SphereKind kind) {
  return kind == SphereKind::kMirror ? options.mirror_radius_m : options.matte_radius_m;
}

// The sphere hints[i] says: a fixed one as given, another refined near where it says (nullopt
// when no outline is there). InvalidInput when a fixed hint is not a sphere's outline.
StatusOr<std::optional<DetectedSphere>> SphereAtHint(const ViewStats& stats, const CameraIntrinsics* intrinsics,
                                                     const SphereDetectionOptions& options, size_t i) {
  const SphereHint& hint = options.hints[i];
  DetectedSphere sphere;
  sphere.kind = hint.kind;
  sphere.radius_m = PhysicalRadius(options, hint.kind);
  if (hint.fixed) {
    sphere.source = "fixed";
    sphere.outline_center_px = hint.center_px;
    sphere.outline_radius_px = hint.radius_px;
    sphere.confidence = 1;
    CircleFit circle;
    circle.center = hint.center_px;
    circle.radius = hint.radius_px;
    FillOrthographic(circle, &sphere);
    if (intrinsics) {
      std::vector<Eigen::Vector2d> outline;
      for (int k = 0; k < 64; ++k) {
        outline.push_back(hint.center_px +
                          hint.radius_px * Eigen::Vector2d(std::cos(2 * M_PI * k / 64), std::sin(2 * M_PI * k / 64)));
      }
      if (!FitCone(outline, *intrinsics, options, &sphere)) {
        return InvalidInput("SphereDetectionOptions.hints[" + std::to_string(i) + "]: not a sphere's outline");
      }
    }
  } else {
    sphere.source = "hint";
    if (!RefineSphere(stats.max, hint.center_px, hint.radius_px, intrinsics, options, &sphere))
      return std::optional<DetectedSphere>();
    sphere.confidence = static_cast<double>(sphere.edge_inliers) / options.profiles;
  }
  Classify(stats, &sphere);
  return std::optional<DetectedSphere>(sphere);
}

// Circles found by Hough on the maximum and the median image, each rendered two ways (clipped at
// its 90th percentile; above its median, clipped at its 99th) and log-compressed, shrunk to
// max_hough_side_px (`*scale`); both of OpenCV's methods. The candidates of every run are pooled
// by rank, near-duplicates dropped, at most max_candidates. In the shrunk image's pixels.
std::vector<cv::Vec3f> HoughCandidates(const ViewStats& stats, const SphereDetectionOptions& options, double* scale) {
  const int side = std::max(stats.max.cols, stats.max.rows);
  *scale = std::min(1.0, static_cast<double>(options.max_hough_side_px) / side);
  const double max_radius =
      options.max_radius_px > 0 ? options.max_radius_px : 0.5 * std::min(stats.max.cols, stats.max.rows);
  const int min_r = std::max(2, static_cast<int>(options.min_radius_px * *scale));
  const int max_r = std::max(min_r + 1, static_cast<int>(std::ceil(max_radius * *scale)));
  std::vector<std::vector<cv::Vec3f>> runs;
  for (const cv::Mat* source : {&stats.max, &stats.median}) {
    std::vector<float> all(source->begin<float>(), source->end<float>());
    const double floor = Percentile(all, 0.5), p90 = Percentile(all, 0.90), p99 = Percentile(all, 0.99);
    // Two renderings of each: the image clipped at its 90th percentile, which brings faint
    // outlines (a mirror's dark reflection of the room) up to the brightest level; and the
    // image above its background (the median pixel), clipped at its 99th percentile, in which a
    // small scene's spheres stand out from the noise (in the first they sink to the noise floor
    // when they cover less than a tenth of the frame: found by the two-mirror test, p90 108
    // against spheres of 1,100 to 16,000). Clipping keeps highlights from dominating the gradients.
    const std::pair<double, double> renderings[] = {{0.0, std::max(p90, 1e-6)}, {floor, std::max(p99 - floor, 1e-6)}};
    for (const auto& [below, top] : renderings) {
      const double knee = std::max(1e-6, 0.05 * top);
      cv::Mat clipped, compressed, small, img8;
      cv::min(cv::max(*source - below, 0.0), top, clipped);
      cv::log(clipped / knee + 1.0, compressed);
      cv::resize(compressed, small, cv::Size(), *scale, *scale, cv::INTER_AREA);
      cv::normalize(small, img8, 0, 255, cv::NORM_MINMAX, CV_8U);
      cv::GaussianBlur(img8, img8, cv::Size(), 1.0);
      runs.emplace_back();
      cv::HoughCircles(img8, runs.back(), cv::HOUGH_GRADIENT_ALT, 1.5, 2.0 * min_r, 300, 0.5, min_r, max_r);
      runs.emplace_back();
      cv::HoughCircles(img8, runs.back(), cv::HOUGH_GRADIENT, 1.0, 2.0 * min_r, 100, 20, min_r, max_r);
    }
  }
  std::vector<cv::Vec3f> circles;
  for (size_t rank = 0; static_cast<int>(circles.size()) < options.max_candidates; ++rank) {
    bool any = false;
    for (const auto& run : runs) {
      if (rank >= run.size() || static_cast<int>(circles.size()) >= options.max_candidates) continue;
      any = true;
      const cv::Vec3f c = run[rank];
      bool seen = false;
      for (const cv::Vec3f& d : circles) {
        seen |= std::hypot(c[0] - d[0], c[1] - d[1]) < 0.1 * d[2] && std::abs(c[2] - d[2]) < 0.1 * d[2];
      }
      if (!seen) circles.push_back(c);
    }
    if (!any) break;
  }
  return circles;
}

// Each Hough circle (shrunk by `scale`) refined to an outline on the full-size maximum image and
// classified; dropped when no outline is there, when it repeats a sphere already `placed`, or
// when it lies inside a larger candidate (a smaller circle inside a sphere is a feature of it,
// e.g. the ring of an LED ring's highlights on a mirror).
std::vector<DetectedSphere> RefineCandidates(const ViewStats& stats, const std::vector<cv::Vec3f>& circles,
                                             double scale, const CameraIntrinsics* intrinsics,
                                             const SphereDetectionOptions& options,
                                             const std::vector<DetectedSphere>& placed) {
  std::vector<DetectedSphere> refined;
  for (const cv::Vec3f& circle : circles) {
    DetectedSphere sphere;
    sphere.source = "hough";
    if (!RefineSphere(stats.max, Eigen::Vector2d(circle[0], circle[1]) / scale, circle[2] / scale, intrinsics, options,
                      &sphere)) {
      Log()->debug("Hough candidate ({:.1f}, {:.1f}) r {:.1f} px: no outline ({} edge points)", circle[0] / scale,
                   circle[1] / scale, circle[2] / scale, sphere.edge_points);
      continue;
    }
    bool duplicate = false;
    for (const auto& other : placed) {
      duplicate |= (other.outline_center_px - sphere.outline_center_px).norm() <
                   0.5 * (other.outline_radius_px + sphere.outline_radius_px);
    }
    if (duplicate) continue;
    bool inside_larger = false;
    for (auto it = refined.begin(); it != refined.end();) {
      const bool overlap = (it->outline_center_px - sphere.outline_center_px).norm() <
                           0.5 * (it->outline_radius_px + sphere.outline_radius_px);
      if (overlap && it->outline_radius_px >= sphere.outline_radius_px) inside_larger = true;
      it = overlap && it->outline_radius_px < sphere.outline_radius_px ? refined.erase(it) : it + 1;
    }
    if (inside_larger) continue;
    Classify(stats, &sphere);
    Log()->debug(
        "Hough candidate ({:.1f}, {:.1f}) r {:.1f} px -> ({:.2f}, {:.2f}) r {:.2f}, {} of {} edge points, median "
        "in {:.1f} around {:.1f}, bright fraction {:.3f}",
        circle[0] / scale, circle[1] / scale, circle[2] / scale, sphere.outline_center_px.x(),
        sphere.outline_center_px.y(), sphere.outline_radius_px, sphere.edge_inliers, sphere.edge_points,
        sphere.median_inside, sphere.median_around, sphere.bright_fraction);
    refined.push_back(sphere);
  }
  return refined;
}

// Greedy assignment of the refined candidates to the spheres still `wanted` (mirror, matte): the
// best-scoring candidate of each kind first, a candidate to one kind. Appends to `spheres`.
void AssignKinds(const std::vector<DetectedSphere>& refined, const SphereDetectionOptions& options, int wanted[2],
                 std::vector<DetectedSphere>* spheres) {
  std::vector<bool> taken(refined.size(), false);
  for (int k = 0; k < 2; ++k) {
    const SphereKind kind = k == 0 ? SphereKind::kMirror : SphereKind::kMatte;
    while (wanted[k] > 0) {
      int best = -1;
      double best_score = 0;
      for (size_t i = 0; i < refined.size(); ++i) {
        if (taken[i]) continue;
        const double mirror = MirrorScore(refined[i]), matte = MatteScore(refined[i]);
        const double own = kind == SphereKind::kMirror ? mirror : matte;
        const double other = kind == SphereKind::kMirror ? matte : mirror;
        const double edge = static_cast<double>(refined[i].edge_inliers) / options.profiles;
        // Ties (both scores saturate at 1) go to the candidate that looks most like its kind: the
        // matte sphere lit over more of its disc than a matte object beside it, the mirror with
        // the fewer bright pixels (found by the two-mirror test, where the object ball won a tie).
        const double likeness =
            kind == SphereKind::kMirror ? 1 - refined[i].bright_fraction : refined[i].bright_fraction;
        const double score = own * edge + 1e-3 * likeness;
        if (own > other && own > 0.2 && score > best_score) {
          best = static_cast<int>(i);
          best_score = score;
        }
      }
      if (best < 0) break;
      taken[best] = true;
      DetectedSphere sphere = refined[best];
      sphere.kind = kind;
      sphere.radius_m = PhysicalRadius(options, kind);
      if (sphere.perspective && sphere.radius_m > 0) {
        sphere.center_in_cam = sphere.direction_in_cam * (sphere.radius_m / std::sin(sphere.angular_radius_rad));
      }
      const double own = kind == SphereKind::kMirror ? MirrorScore(sphere) : MatteScore(sphere);
      const double other = kind == SphereKind::kMirror ? MatteScore(sphere) : MirrorScore(sphere);
      sphere.confidence = std::min(1.0, static_cast<double>(sphere.edge_inliers) / options.profiles) * (own - other);
      spheres->push_back(sphere);
      --wanted[k];
    }
  }
}

}  // namespace

StatusOr<SphereDetectionResult> DetectSpheres(const ViewStats& stats, const CameraIntrinsics* intrinsics,
                                              const SphereDetectionOptions& options, int view) {
  const auto start = std::chrono::steady_clock::now();
  M23_RETURN_IF_ERROR(options.Check());
  M23_RETURN_IF_ERROR(CheckDetectionInputs(stats, intrinsics));
  SphereDetectionResult result;
  result.view = view;
  const std::string where = "view " + std::to_string(view);
  int wanted[2] = {options.mirror_count, options.matte_count};

  for (size_t i = 0; i < options.hints.size(); ++i) {
    M23_ASSIGN_OR_RETURN(std::optional<DetectedSphere> sphere, SphereAtHint(stats, intrinsics, options, i));
    const SphereHint& hint = options.hints[i];
    if (!sphere) {
      result.message = std::string("no ") + SphereKindName(hint.kind) + " sphere found in " + where +
                       ": no outline near hints[" + std::to_string(i) + "] (centre " +
                       std::to_string(hint.center_px.x()) + ", " + std::to_string(hint.center_px.y()) + ", radius " +
                       std::to_string(hint.radius_px) + " px)";
      return result;
    }
    result.spheres.push_back(*sphere);
    --wanted[hint.kind == SphereKind::kMirror ? 0 : 1];
  }
  if (wanted[0] > 0 || wanted[1] > 0) {
    double scale = 1;
    const std::vector<cv::Vec3f> circles = HoughCandidates(stats, options, &scale);
    result.candidates = static_cast<int>(circles.size());
    AssignKinds(RefineCandidates(stats, circles, scale, intrinsics, options, result.spheres), options, wanted,
                &result.spheres);
  }
  std::stable_sort(result.spheres.begin(), result.spheres.end(),
                   [](const DetectedSphere& a, const DetectedSphere& b) { return a.kind < b.kind; });
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  for (int k = 0; k < 2; ++k) {
    if (wanted[k] > 0) {
      const char* name = k == 0 ? "mirror" : "matte";
      result.message = std::string("no ") + name + " sphere found in " + where + ": " +
                       std::to_string(result.candidates) + " Hough candidates, " + std::to_string(wanted[k]) +
                       " more " + name + " sphere(s) expected; none " +
                       (k == 0 ? "dark in the median with small moving highlights in the maximum"
                               : "bright in the median and over most of its disc in the maximum") +
                       " (give a hint in the rig config)";
      return result;
    }
  }
  result.usable_ = true;
  result.message = std::to_string(result.spheres.size()) + " sphere(s) found in " + where + " from " +
                   std::to_string(result.candidates) + " Hough candidates";
  for (const auto& s : result.spheres) {
    Log()->debug("{} sphere at ({:.2f}, {:.2f}) r {:.2f} px, residual {:.3f} px, {} of {} edge points, conf {:.2f}",
                 SphereKindName(s.kind), s.center_px.x(), s.center_px.y(), s.radius_px, s.residual_px, s.edge_inliers,
                 s.edge_points, s.confidence);
  }
  return result;
}

}  // namespace m23
