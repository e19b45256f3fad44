#include "capture/calibration/light_calibration.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <deque>

#include "capture/calibration/internal/sphere_fit.h"
#include "core/conventions.h"
#include "core/file_util.h"
#include "core/geometry.h"
#include "core/logging.h"
#include "core/time.h"
#include "lights/lights.h"

namespace m23 {
namespace fs = std::filesystem;
namespace {

std::shared_ptr<spdlog::logger> Log() {
  return GetLogger("calibration");
}

Json Vec(const Eigen::Vector3d& v) {
  return Json::array({v.x(), v.y(), v.z()});
}
Json Vec(const Eigen::Vector2d& v) {
  return Json::array({v.x(), v.y()});
}

double Median(std::vector<double> values) {
  if (values.empty()) return 0;
  const size_t mid = values.size() / 2;
  std::nth_element(values.begin(), values.begin() + mid, values.end());
  return values[mid];
}

// Float copy of a frame with the ambient frame subtracted (ambient may be empty).
cv::Mat Subtracted(const cv::Mat& frame, const cv::Mat& ambient) {
  cv::Mat f;
  frame.convertTo(f, CV_32F);
  if (!ambient.empty()) {
    cv::Mat a;
    ambient.convertTo(a, CV_32F);
    f -= a;
  }
  return f;
}

// The pixels of a sphere's disc (inside `fraction` of the outline) with their normals.
struct DiscPixel {
  cv::Point pixel;
  Eigen::Vector3d normal;
};

std::vector<DiscPixel> DiscPixels(const DetectedSphere& sphere, const CameraIntrinsics* intrinsics, double fraction,
                                  cv::Size size) {
  std::vector<DiscPixel> pixels;
  const double r = fraction * sphere.outline_radius_px;
  const Eigen::Vector2d c = sphere.outline_center_px;
  for (int y = std::max(0, static_cast<int>(c.y() - r)); y <= std::min(size.height - 1, static_cast<int>(c.y() + r));
       ++y) {
    for (int x = std::max(0, static_cast<int>(c.x() - r)); x <= std::min(size.width - 1, static_cast<int>(c.x() + r));
         ++x) {
      if (std::hypot(x - c.x(), y - c.y()) > r) continue;
      const auto n = sphere.NormalAt(Eigen::Vector2d(x, y), intrinsics);
      if (n) pixels.push_back({cv::Point(x, y), *n});
    }
  }
  return pixels;
}

// Robust Lambertian fit on the matte sphere: g(p) = n(p) . b over the lit pixels, Huber IRLS
// (docs/light-calibration.md); b = intensity * direction.
struct MatteFit {
  bool ok = false;
  Eigen::Vector3d direction = Eigen::Vector3d::Zero();
  double intensity = 0;
  Eigen::Vector3d rgb = Eigen::Vector3d::Zero();  // R, G, B
  double residual = 0;
  int pixels = 0;
};

MatteFit FitMatte(const cv::Mat& frame_f, const cv::Mat& raw, const std::vector<DiscPixel>& disc,
                  const Eigen::Vector3d& seed_direction, const LightCalibrationOptions& options) {
  MatteFit fit;
  const int channels = frame_f.channels();
  const double clip = options.highlight.saturation_fraction * options.highlight.saturation_level;
  struct Sample {
    Eigen::Vector3d n;
    double g;
    Eigen::Vector3d rgb;
  };
  std::vector<Sample> samples;
  samples.reserve(disc.size());
  for (const DiscPixel& p : disc) {
    bool saturated = false;
    Eigen::Vector3d rgb;
    if (channels == 3) {
      const cv::Vec3f v = frame_f.at<cv::Vec3f>(p.pixel);
      rgb = Eigen::Vector3d(v[2], v[1], v[0]);
      if (raw.depth() == CV_16U) {
        const cv::Vec3w w = raw.at<cv::Vec3w>(p.pixel);
        saturated = w[0] >= clip || w[1] >= clip || w[2] >= clip;
      } else {
        const cv::Vec3f w = raw.at<cv::Vec3f>(p.pixel);
        saturated = w[0] >= clip || w[1] >= clip || w[2] >= clip;
      }
    } else {
      const double v = frame_f.at<float>(p.pixel);
      rgb = Eigen::Vector3d(v, v, v);
      saturated = (raw.depth() == CV_16U ? raw.at<uint16_t>(p.pixel) : raw.at<float>(p.pixel)) >= clip;
    }
    if (!saturated) samples.push_back({p.normal, rgb.mean(), rgb});
  }
  if (samples.size() < 10) return fit;
  Eigen::Vector3d l = seed_direction.normalized();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  std::vector<double> w(samples.size(), 1.0);
  double sigma = 0;
  for (int iteration = 0; iteration < options.irls_iterations; ++iteration) {
    Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
    Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
    double ss = 0, sg = 0;
    int used = 0;
    for (size_t i = 0; i < samples.size(); ++i) {
      const double s = samples[i].n.dot(l);
      if (s < options.min_lit_cosine) continue;
      a += w[i] * samples[i].n * samples[i].n.transpose();
      rhs += w[i] * samples[i].n * samples[i].g;
      ss += w[i] * s * s;
      sg += w[i] * s * samples[i].g;
      ++used;
    }
    if (used < 10) return fit;
    if (options.refine_direction_on_matte) {
      b = a.ldlt().solve(rhs);
      if (!b.allFinite() || !(b.norm() > 0)) return fit;
      l = b.normalized();
    } else {
      b = l * (sg / ss);
    }
    // Huber weights from the residuals of the lit pixels, scale by the MAD.
    std::vector<double> residuals;
    for (const Sample& sample : samples) {
      if (sample.n.dot(l) >= options.min_lit_cosine) residuals.push_back(sample.g - sample.n.dot(b));
    }
    for (double& r : residuals) r = std::abs(r);
    sigma = std::max(1.4826 * Median(residuals), 1e-6 * b.norm());
    const double delta = options.huber_k * sigma;
    for (size_t i = 0; i < samples.size(); ++i) {
      const double r = std::abs(samples[i].g - samples[i].n.dot(b));
      w[i] = r <= delta ? 1.0 : delta / r;
    }
  }
  // Channels along the final direction, with the same weights: rho_c = sum w s I_c / sum w s^2.
  Eigen::Vector3d num = Eigen::Vector3d::Zero();
  double den = 0, sum_r2 = 0, sum_w = 0, sum_g = 0;
  int used = 0;
  for (size_t i = 0; i < samples.size(); ++i) {
    const double s = samples[i].n.dot(l);
    if (s < options.min_lit_cosine) continue;
    num += w[i] * s * samples[i].rgb;
    den += w[i] * s * s;
    const double r = samples[i].g - samples[i].n.dot(b);
    sum_r2 += w[i] * r * r;
    sum_w += w[i];
    sum_g += samples[i].g;
    ++used;
  }
  fit.ok = den > 0 && used >= 10;
  fit.direction = l;
  fit.intensity = b.norm();
  fit.rgb = num / den;
  fit.pixels = used;
  fit.residual = sum_g > 0 ? std::sqrt(sum_r2 / sum_w) / (sum_g / used) : 0;
  return fit;
}

}  // namespace

Status HighlightOptions::Check() const {
  if (!(saturation_level > 0)) return InvalidInput("HighlightOptions.saturation_level must be > 0");
  if (!(saturation_fraction > 0 && saturation_fraction <= 1)) {
    return InvalidInput("HighlightOptions.saturation_fraction must be in (0, 1]");
  }
  if (!(threshold_fraction > 0 && threshold_fraction < 1)) {
    return InvalidInput("HighlightOptions.threshold_fraction must be in (0, 1)");
  }
  if (!(disc_fraction > 0 && disc_fraction <= 1))
    return InvalidInput("HighlightOptions.disc_fraction must be in (0, 1]");
  if (!(min_peak >= 0)) return InvalidInput("HighlightOptions.min_peak must be >= 0");
  if (!(min_peak_to_median > 1)) return InvalidInput("HighlightOptions.min_peak_to_median must be > 1");
  return Status::Ok();
}

Status LightCalibrationOptions::Check() const {
  M23_RETURN_IF_ERROR(spheres.Check().WithContext("LightCalibrationOptions.spheres"));
  M23_RETURN_IF_ERROR(highlight.Check().WithContext("LightCalibrationOptions.highlight"));
  if (!(min_lit_cosine >= 0 && min_lit_cosine < 1)) {
    return InvalidInput("LightCalibrationOptions.min_lit_cosine must be in [0, 1)");
  }
  if (!(matte_disc_fraction > 0 && matte_disc_fraction <= 1)) {
    return InvalidInput("LightCalibrationOptions.matte_disc_fraction must be in (0, 1]");
  }
  if (!(huber_k > 0)) return InvalidInput("LightCalibrationOptions.huber_k must be > 0");
  if (irls_iterations < 1) return InvalidInput("LightCalibrationOptions.irls_iterations must be >= 1");
  if (!(nominal_light_distance_m >= 0)) {
    return InvalidInput("LightCalibrationOptions.nominal_light_distance_m must be >= 0");
  }
  if (!(max_sphere_disagreement_deg > 0)) {
    return InvalidInput("LightCalibrationOptions.max_sphere_disagreement_deg must be > 0");
  }
  if (!(max_nominal_deviation_deg > 0)) {
    return InvalidInput("LightCalibrationOptions.max_nominal_deviation_deg must be > 0");
  }
  for (size_t i = 0; i < nominal_directions.size(); ++i) {
    if (!(nominal_directions[i].norm() > 1e-9) || !nominal_directions[i].allFinite()) {
      return InvalidInput("LightCalibrationOptions.nominal_directions[" + std::to_string(i) +
                          "] must be finite and non-zero");
    }
  }
  return Status::Ok();
}

Highlight FindHighlight(const cv::Mat& frame, const cv::Mat& ambient, const DetectedSphere& sphere,
                        const HighlightOptions& options) {
  Highlight h;
  const cv::Mat f = Subtracted(frame, ambient);
  const cv::Mat lum = Luminance(f);
  const double clip = options.saturation_fraction * options.saturation_level;
  cv::Mat raw_max;  // per pixel, the largest channel of the raw frame (saturation is per channel)
  {
    cv::Mat raw_f;
    frame.convertTo(raw_f, CV_32F);
    if (raw_f.channels() == 3) {
      std::vector<cv::Mat> planes;
      cv::split(raw_f, planes);
      cv::max(planes[0], planes[1], raw_max);
      cv::max(raw_max, planes[2], raw_max);
    } else {
      raw_max = raw_f;
    }
  }
  const Eigen::Vector2d c = sphere.outline_center_px;
  const double r = options.disc_fraction * sphere.outline_radius_px;
  const cv::Rect roi = cv::Rect(static_cast<int>(std::floor(c.x() - r)), static_cast<int>(std::floor(c.y() - r)),
                                static_cast<int>(2 * r) + 2, static_cast<int>(2 * r) + 2) &
                       cv::Rect(0, 0, frame.cols, frame.rows);
  if (roi.empty()) {
    h.message = "sphere outside the image";
    return h;
  }
  auto inside = [&](int x, int y) { return std::hypot(x - c.x(), y - c.y()) <= r; };
  double peak = -1;
  cv::Point peak_at;
  std::vector<double> values;
  for (int y = roi.y; y < roi.y + roi.height; ++y) {
    for (int x = roi.x; x < roi.x + roi.width; ++x) {
      if (!inside(x, y)) continue;
      const double v = lum.at<float>(y, x);
      values.push_back(v);
      if (v > peak) {
        peak = v;
        peak_at = cv::Point(x, y);
      }
    }
  }
  const double median = Median(values);
  h.peak = peak;
  if (!(peak > options.min_peak) || !(peak > options.min_peak_to_median * std::max(median, 1e-9))) {
    char buffer[160];
    std::snprintf(buffer, sizeof(buffer), "no highlight: peak %.1f, disc median %.1f (need > %.1f and > %.0fx)", peak,
                  median, options.min_peak, options.min_peak_to_median);
    h.message = buffer;
    return h;
  }
  // The blob: pixels connected (8-neighbours) to the peak that are above threshold_fraction of the
  // peak, weighted by their excess over it; or, when the peak is clipped over a core of at least a
  // quarter of that blob, the clipped core taken as a unit (its pixels' levels say nothing). A
  // clipped core smaller than that (a few pixels of a short highlight frame's brightest LEDs) keeps
  // the weighted centroid: its clipped pixels are only slightly under-weighted.
  struct Blob {
    double sw = 0, sx = 0, sy = 0;
    int pixels = 0;
  };
  auto flood = [&](const auto& member, const auto& weight) {
    Blob blob;
    cv::Mat visited(roi.size(), CV_8U, cv::Scalar(0));
    std::deque<cv::Point> queue = {peak_at};
    visited.at<uint8_t>(peak_at - roi.tl()) = 1;
    while (!queue.empty()) {
      const cv::Point p = queue.front();
      queue.pop_front();
      const double w = weight(p);
      blob.sw += w;
      blob.sx += w * p.x;
      blob.sy += w * p.y;
      ++blob.pixels;
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          const cv::Point q(p.x + dx, p.y + dy);
          if (!roi.contains(q) || visited.at<uint8_t>(q - roi.tl()) || !inside(q.x, q.y) || !member(q.x, q.y)) continue;
          visited.at<uint8_t>(q - roi.tl()) = 1;
          queue.push_back(q);
        }
      }
    }
    return blob;
  };
  const double threshold = options.threshold_fraction * peak;
  Blob blob = flood([&](int x, int y) { return lum.at<float>(y, x) > threshold; },
                    [&](const cv::Point& p) { return lum.at<float>(p) - threshold; });
  if (raw_max.at<float>(peak_at) >= clip) {
    const Blob core =
        flood([&](int x, int y) { return raw_max.at<float>(y, x) >= clip && lum.at<float>(y, x) > threshold; },
              [](const cv::Point&) { return 1.0; });
    h.clipped_pixels = core.pixels;
    if (4 * core.pixels >= blob.pixels) {
      h.saturated = true;
      blob = core;
    }
  }
  h.pixels = blob.pixels;
  if (!(blob.sw > 0)) {
    h.message = "no highlight: empty blob";
    return h;
  }
  h.pixel = Eigen::Vector2d(blob.sx / blob.sw, blob.sy / blob.sw);
  h.found = true;
  return h;
}

StatusOr<LightCalibrationResult> CalibrateLights(const std::vector<CalibrationFrame>& frames, const FrameLoader& load,
                                                 const cv::Mat& ambient, const CameraIntrinsics* intrinsics,
                                                 const LightCalibrationOptions& options, int view,
                                                 const HighlightFrames* highlights) {
  M23_RETURN_IF_ERROR(options.Check());
  if (frames.empty()) return InvalidInput("CalibrateLights: no frames");
  ViewStatsAccumulator accumulator;
  for (size_t i = 0; i < frames.size(); ++i) {
    M23_ASSIGN_OR_RETURN(cv::Mat frame, load(static_cast<int>(i)));
    cv::Mat lit = ambient.empty() ? frame : Subtracted(frame, ambient);
    M23_RETURN_IF_ERROR(accumulator.Add(lit).WithContext(frames[i].image));
  }
  M23_ASSIGN_OR_RETURN(ViewStats stats, accumulator.Finish());
  const CameraIntrinsics* camera = options.orthographic ? nullptr : intrinsics;
  M23_ASSIGN_OR_RETURN(SphereDetectionResult spheres, DetectSpheres(stats, camera, options.spheres, view));
  if (!spheres.usable()) {
    LightCalibrationResult result;
    result.spheres = spheres;
    result.message = spheres.message;
    return result;
  }
  return CalibrateLightsWithSpheres(frames, load, ambient, intrinsics, spheres, options, highlights);
}

namespace {

int ValidMirrors(const CalibratedLight& light) {
  int valid = 0;
  for (const auto& obs : light.mirrors) valid += obs.valid ? 1 : 0;
  return valid;
}

// The rays reflected toward one light by the mirror spheres that saw its highlight.
struct ReflectedRays {
  std::vector<Eigen::Vector3d> origins, directions;  // surface points and directions, camera frame
};

// Each mirror sphere's highlight of the light in `frame`, its reflected direction (re-aimed from
// the sphere's centre at the nominal distance when one is given), into `light`: the mean
// direction, `usable` when any mirror saw it. Returns the rays for triangulation (perspective
// only, spheres of known centre).
ReflectedRays ObserveMirrors(const cv::Mat& frame, const cv::Mat& ambient, const SphereDetectionResult& spheres,
                             const std::vector<const DetectedSphere*>& mirrors, const CameraIntrinsics* camera,
                             const LightCalibrationOptions& options, CalibratedLight* light) {
  ReflectedRays rays;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (const DetectedSphere* sphere : mirrors) {
    MirrorObservation obs;
    obs.sphere = static_cast<int>(sphere - spheres.spheres.data());
    obs.highlight = FindHighlight(frame, ambient, *sphere, options.highlight);
    if (obs.highlight.found) {
      Eigen::Vector3d view, point;
      const auto n = sphere->NormalAt(obs.highlight.pixel, camera, &view, &point);
      if (n) {
        obs.direction = ReflectViewRay(view, *n);
        obs.valid = true;
        if (camera && sphere->center_in_cam) {
          obs.surface_point_in_cam = point;
          rays.origins.push_back(point);
          rays.directions.push_back(obs.direction);
          if (options.nominal_light_distance_m > 0) {
            // Re-aim from the sphere's centre to the light placed at the nominal distance.
            const Eigen::Vector3d light_at = point + options.nominal_light_distance_m * obs.direction;
            obs.direction = (light_at - *sphere->center_in_cam).normalized();
          }
        }
        if (obs.highlight.saturated) light->flags.push_back("saturated");
      } else {
        obs.highlight.message = "highlight centroid off the sphere";
      }
    }
    if (obs.valid) sum += obs.direction;
    light->mirrors.push_back(obs);
  }
  if (ValidMirrors(*light) > 0) {
    light->direction = sum.normalized();
    light->usable = true;
  } else if (!mirrors.empty()) {
    light->flags.push_back("no_highlight");
  }
  return rays;
}

// Near light: the point closest to the reflected rays (two or more), when it lies in front of
// every mirror.
void TriangulateNearLight(const ReflectedRays& rays, CalibratedLight* light) {
  if (rays.origins.size() < 2) return;
  double rms = 0;
  const auto p = ClosestPointToLines(rays.origins, rays.directions, &rms);
  if (!p) return;
  bool in_front = true;
  for (size_t k = 0; k < rays.origins.size(); ++k) in_front &= (*p - rays.origins[k]).dot(rays.directions[k]) > 0;
  if (in_front) {
    light->position_in_cam = *p;
    light->position_residual_m = rms;
  } else {
    light->flags.push_back("position_behind");
  }
}

// Disagreement between mirror spheres (two or more saw the light): the angular residual to the
// near-light position, else the pairwise angles. A warning when beyond the limit.
std::optional<std::string> CheckMirrorAgreement(const ReflectedRays& rays, const LightCalibrationOptions& options,
                                                CalibratedLight* light) {
  if (ValidMirrors(*light) < 2) return std::nullopt;
  double worst = 0;
  if (light->position_in_cam) {
    for (size_t k = 0; k < rays.origins.size(); ++k) {
      worst = std::max(worst, AngleBetweenDeg(*light->position_in_cam - rays.origins[k], rays.directions[k]));
    }
  } else {
    for (size_t a = 0; a < light->mirrors.size(); ++a) {
      for (size_t b = a + 1; b < light->mirrors.size(); ++b) {
        if (light->mirrors[a].valid && light->mirrors[b].valid) {
          worst = std::max(worst, AngleBetweenDeg(light->mirrors[a].direction, light->mirrors[b].direction));
        }
      }
    }
  }
  if (worst <= options.max_sphere_disagreement_deg) return std::nullopt;
  light->flags.push_back("spheres_disagree");
  return fmt::format("light {} ({}): mirror spheres disagree by {:.2f} degrees (limit {:.2f})", light->channel,
                     light->image, worst, options.max_sphere_disagreement_deg);
}

// Matte sphere: the light's intensity and colour, and a check of its direction (or the direction
// itself when no mirror saw it).
void FitMatteForLight(const cv::Mat& frame, const cv::Mat& ambient, const DetectedSphere& matte,
                      const std::vector<DiscPixel>& matte_disc, const LightCalibrationOptions& options,
                      CalibratedLight* light) {
  const cv::Mat f = Subtracted(frame, ambient);
  Eigen::Vector3d seed = light->usable ? light->direction : Eigen::Vector3d(0, 0, -1);
  if (light->usable && light->position_in_cam && matte.center_in_cam) {
    seed = (*light->position_in_cam - *matte.center_in_cam).normalized();
  }
  LightCalibrationOptions matte_options = options;
  if (!light->usable) matte_options.refine_direction_on_matte = true;
  const MatteFit fit = FitMatte(f, frame, matte_disc, seed, matte_options);
  if (!fit.ok) {
    light->flags.push_back("matte_fit_failed");
    return;
  }
  light->intensity = fit.intensity;
  light->color_rgb = fit.rgb / fit.intensity;
  light->matte_residual = fit.residual;
  light->matte_pixels = fit.pixels;
  if (options.refine_direction_on_matte || !light->usable) {
    light->matte_direction = fit.direction;
    light->matte_mirror_angle_deg = light->usable ? AngleBetweenDeg(fit.direction, seed) : 0;
  }
  if (!light->usable) {
    light->direction = fit.direction;
    light->usable = true;
    light->flags.push_back("direction_from_matte");
  }
}

// Intensities relative to the mean over the lights with a matte fit (= 1); radiant intensities
// likewise, for the lights with a position when the matte's centre is known.
void NormaliseIntensities(const DetectedSphere* matte, LightCalibrationResult* result) {
  double sum_i = 0, sum_radiant = 0;
  int n_i = 0, n_radiant = 0;
  for (const auto& light : result->lights) {
    if (light.intensity > 0) {
      sum_i += light.intensity;
      ++n_i;
    }
  }
  const bool matte_centre = matte != nullptr && matte->center_in_cam.has_value();
  for (auto& light : result->lights) {
    if (light.intensity > 0 && light.position_in_cam && matte_centre) {
      light.radiant_intensity = RadiantIntensity(light.intensity, *light.position_in_cam, *matte->center_in_cam);
      sum_radiant += light.radiant_intensity;
      ++n_radiant;
    }
  }
  for (auto& light : result->lights) {
    if (n_i > 0 && light.intensity > 0) light.intensity /= sum_i / n_i;
    if (n_radiant > 0 && light.radiant_intensity > 0) light.radiant_intensity /= sum_radiant / n_radiant;
  }
}

}  // namespace

StatusOr<LightCalibrationResult> CalibrateLightsWithSpheres(const std::vector<CalibrationFrame>& frames,
                                                            const FrameLoader& load, const cv::Mat& ambient,
                                                            const CameraIntrinsics* intrinsics,
                                                            const SphereDetectionResult& spheres,
                                                            const LightCalibrationOptions& options,
                                                            const HighlightFrames* highlights) {
  const auto start = SteadyClock::now();
  M23_RETURN_IF_ERROR(options.Check());
  if (!options.nominal_directions.empty() && options.nominal_directions.size() != frames.size()) {
    return InvalidInput("LightCalibrationOptions.nominal_directions has " +
                        std::to_string(options.nominal_directions.size()) + " entries for " +
                        std::to_string(frames.size()) + " frames");
  }
  const CameraIntrinsics* camera = options.orthographic ? nullptr : intrinsics;
  LightCalibrationResult result;
  result.spheres = spheres;
  result.perspective = camera != nullptr;
  result.highlight_frames = highlights != nullptr;
  const std::vector<const DetectedSphere*> mirrors = spheres.OfKind(SphereKind::kMirror);
  const std::vector<const DetectedSphere*> mattes = spheres.OfKind(SphereKind::kMatte);
  std::vector<DiscPixel> matte_disc;

  for (size_t i = 0; i < frames.size(); ++i) {
    M23_ASSIGN_OR_RETURN(cv::Mat frame, load(static_cast<int>(i)));
    if (!ambient.empty() && (ambient.size() != frame.size() || ambient.type() != frame.type())) {
      return InvalidInput(frames[i].image + ": the ambient frame's size or type differs from the frame's");
    }
    if (matte_disc.empty() && !mattes.empty()) {
      matte_disc = DiscPixels(*mattes[0], camera, options.matte_disc_fraction, frame.size());
    }
    CalibratedLight light;
    light.index = static_cast<int>(i);
    light.channel = frames[i].channel >= 0 ? frames[i].channel : static_cast<int>(i);
    light.image = frames[i].image;
    cv::Mat highlight_frame = frame;
    const cv::Mat* highlight_ambient = &ambient;
    if (highlights != nullptr && !mirrors.empty()) {
      M23_ASSIGN_OR_RETURN(highlight_frame, highlights->load(static_cast<int>(i)));
      if (highlight_frame.size() != frame.size() || highlight_frame.type() != frame.type()) {
        return InvalidInput(frames[i].image + ": its highlight frame's size or type differs from the frame's");
      }
      if (!highlights->ambient.empty() &&
          (highlights->ambient.size() != frame.size() || highlights->ambient.type() != frame.type())) {
        return InvalidInput(frames[i].image + ": the ambient highlight frame's size or type differs from the frame's");
      }
      highlight_ambient = &highlights->ambient;
    }
    ReflectedRays rays = ObserveMirrors(highlight_frame, *highlight_ambient, spheres, mirrors, camera, options, &light);
    if (highlights != nullptr && ValidMirrors(light) < static_cast<int>(mirrors.size())) {
      // A highlight frame that misses a highlight (the LED did not light for it): the lit frame's
      // clipped highlights are better than none.
      CalibratedLight lit = light;
      lit.mirrors.clear();
      lit.flags.clear();
      lit.usable = false;
      ReflectedRays lit_rays = ObserveMirrors(frame, ambient, spheres, mirrors, camera, options, &lit);
      if (const int seen = ValidMirrors(light); ValidMirrors(lit) > seen) {
        result.warnings.push_back(fmt::format(
            "light {} ({}): its highlight frame shows {} of {} highlights; they are taken from the lit frame",
            light.channel, light.image, seen, mirrors.size()));
        light = std::move(lit);
        rays = std::move(lit_rays);
        light.flags.push_back("highlight_frame_dark");
      }
    }
    TriangulateNearLight(rays, &light);
    if (auto warning = CheckMirrorAgreement(rays, options, &light)) result.warnings.push_back(*warning);
    if (!mattes.empty()) FitMatteForLight(frame, ambient, *mattes[0], matte_disc, options, &light);
    if (!options.nominal_directions.empty() && light.usable) {
      const double angle = AngleBetweenDeg(light.direction, options.nominal_directions[i].normalized());
      if (angle > options.max_nominal_deviation_deg) {
        light.flags.push_back("off_nominal");
        result.warnings.push_back(fmt::format("light {} ({}): {:.2f} degrees from its nominal direction (limit {:.2f})",
                                              light.channel, light.image, angle, options.max_nominal_deviation_deg));
      }
    }
    Log()->debug("light {}: direction ({:.4f}, {:.4f}, {:.4f}), intensity {:.4f}", light.channel, light.direction.x(),
                 light.direction.y(), light.direction.z(), light.intensity);
    result.lights.push_back(light);
  }

  NormaliseIntensities(mattes.empty() ? nullptr : mattes[0], &result);
  double sum_residual = 0;
  for (const auto& light : result.lights) {
    sum_residual += light.matte_residual;
    if (light.usable) ++result.lights_calibrated;
  }
  result.mean_matte_residual = result.lights.empty() ? 0 : sum_residual / result.lights.size();
  result.seconds = SecondsSince(start);
  result.usable_ = result.lights_calibrated == static_cast<int>(result.lights.size());
  result.message = std::to_string(result.lights_calibrated) + " of " + std::to_string(result.lights.size()) +
                   " lights calibrated in view " + std::to_string(spheres.view) + " (" +
                   std::to_string(mirrors.size()) + " mirror, " + std::to_string(mattes.size()) + " matte sphere(s), " +
                   (result.perspective ? "perspective" : "orthographic") + ")";
  for (const auto& light : result.lights) {
    if (!light.usable) {
      result.message += "; light " + std::to_string(light.channel) + " (" + light.image + ") has no direction: " +
                        (light.mirrors.empty() ? std::string("no sphere") : light.mirrors[0].highlight.message);
      break;
    }
  }
  for (const auto& w : result.warnings) Log()->warn("{}", w);
  Log()->info("{}", result.message);
  return result;
}

Json SpheresToJson(const SphereDetectionResult& spheres) {
  Json list = Json::array();
  for (const auto& s : spheres.spheres) {
    Json entry = {{"kind", SphereKindName(s.kind)},
                  {"center_px", Vec(s.center_px)},
                  {"radius_px", s.radius_px},
                  {"outline_center_px", Vec(s.outline_center_px)},
                  {"outline_radius_px", s.outline_radius_px},
                  {"perspective", s.perspective},
                  {"direction_in_cam", Vec(s.direction_in_cam)},
                  {"angular_radius_deg", s.angular_radius_rad * 180 / M_PI},
                  {"radius_m", s.radius_m},
                  {"residual_px", s.residual_px},
                  {"edge_points", s.edge_points},
                  {"edge_inliers", s.edge_inliers},
                  {"confidence", s.confidence},
                  {"source", s.source},
                  {"median_inside", s.median_inside},
                  {"median_around", s.median_around},
                  {"bright_fraction", s.bright_fraction}};
    if (s.center_in_cam) entry["center_in_cam"] = Vec(*s.center_in_cam);
    list.push_back(entry);
  }
  return {{"view", spheres.view},         {"usable", spheres.usable()},
          {"message", spheres.message},   {"candidates", spheres.candidates},
          {"warnings", spheres.warnings}, {"spheres", list}};
}

Json LightsCalibrationToJson(const LightCalibrationResult& result) {
  Json list = Json::array();
  for (const auto& light : result.lights) {
    // The reader needs intensities > 0 per channel: a channel the matte fit found empty (a pure
    // coloured LED) is written as 1e-6 of the luminance, and flagged.
    const double scale = light.radiant_intensity > 0 ? light.radiant_intensity : light.intensity;
    Eigen::Vector3d rgb = scale > 0 ? Eigen::Vector3d(scale * light.color_rgb) : Eigen::Vector3d::Ones();
    Json flags = light.flags;
    for (int c = 0; c < 3; ++c) {
      if (!(rgb[c] > 1e-6 * std::max(scale, 1e-12))) {
        rgb[c] = 1e-6 * std::max(scale, 1e-12);
        flags.push_back("channel_floor");
      }
    }
    Json highlights = Json::array();
    for (const auto& obs : light.mirrors) {
      Json h = {{"sphere", obs.sphere},
                {"found", obs.highlight.found},
                {"valid", obs.valid},
                {"pixel", Vec(obs.highlight.pixel)},
                {"peak", obs.highlight.peak},
                {"pixels", obs.highlight.pixels},
                {"saturated", obs.highlight.saturated},
                {"clipped_pixels", obs.highlight.clipped_pixels}};
      if (obs.valid) h["direction"] = Vec(obs.direction);
      if (obs.surface_point_in_cam) h["surface_point_in_cam"] = Vec(*obs.surface_point_in_cam);
      if (!obs.highlight.message.empty()) h["message"] = obs.highlight.message;
      highlights.push_back(h);
    }
    Json entry = {{"index", light.index},
                  {"channel", light.channel},
                  {"image", light.image},
                  {"direction", Vec(light.direction)},
                  {"intensity", Vec(rgb)},
                  {"relative_intensity", light.intensity},
                  {"color", Vec(light.color_rgb)},
                  {"matte_residual", light.matte_residual},
                  {"matte_pixels", light.matte_pixels},
                  {"highlights", highlights},
                  {"flags", flags},
                  {"usable", light.usable}};
    if (light.position_in_cam) {
      entry["position"] = Vec(*light.position_in_cam);
      entry["position_residual_m"] = light.position_residual_m;
      entry["radiant_intensity"] = light.radiant_intensity;
    }
    if (light.matte_direction) {
      entry["matte_direction"] = Vec(*light.matte_direction);
      entry["matte_mirror_angle_deg"] = light.matte_mirror_angle_deg;
    }
    list.push_back(entry);
  }
  return {{"frame", kLightsFrameName},
          {"view", result.spheres.view},
          {"perspective", result.perspective},
          {"highlights_from", result.highlight_frames ? "highlight frames" : "lit frames"},
          {"intensity_normalisation",
           "relative_intensity: mean over the view's lights = 1; intensity [r, g, b]: "
           "relative_intensity * color, or the radiant intensity for lights with a position"},
          {"message", result.message},
          {"warnings", result.warnings},
          {"lights", list}};
}

std::string LightsToLp(const LightCalibrationResult& result) {
  std::string out = std::to_string(result.lights.size()) + "\n";
  for (const auto& light : result.lights) {
    const Eigen::Vector3d d = ToYUpZTowardViewer(light.direction);
    const std::string name = light.image.empty() ? "light_" + std::to_string(light.index) : light.image;
    char buffer[64];
    std::snprintf(buffer, sizeof(buffer), " %.6f %.6f %.6f\n", d.x(), d.y(), d.z());
    out += name + buffer;
  }
  return out;
}

Status WriteLightCalibration(const fs::path& dir, const LightCalibrationResult& result) {
  M23_RETURN_IF_ERROR(EnsureDirectory(dir));
  M23_RETURN_IF_ERROR(WriteFileAtomic(dir / "spheres.json", DumpJson(SpheresToJson(result.spheres), 2) + "\n"));
  if (!result.usable()) return Failed("light calibration not usable, lights.json not written: " + result.message);
  M23_RETURN_IF_ERROR(WriteFileAtomic(dir / "lights.json", DumpJson(LightsCalibrationToJson(result), 2) + "\n"));
  return WriteFileAtomic(dir / "lights.lp", LightsToLp(result));
}

}  // namespace m23
