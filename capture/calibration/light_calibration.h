// Light calibration from the spheres of one view: per frame, the light's direction from the
// highlight on each mirror sphere (perspective reflection of the camera ray), its 3D position when
// two or more mirror spheres of known size see it (near light), and its relative intensity and
// colour from a robust Lambertian fit on the matte sphere (docs/light-calibration.md).
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <functional>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "capture/calibration/spheres.h"
#include "core/camera.h"
#include "core/json.h"
#include "core/status.h"

namespace m23 {

/// How to find a highlight on a mirror sphere.
struct HighlightOptions {
  double saturation_level = 65535;    ///< Value at and above which a channel is clipped (> 0).
  double saturation_fraction = 0.98;  ///< A pixel is saturated when a channel reaches this fraction of it, (0, 1].
  double threshold_fraction = 0.3;    ///< Blob: pixels above this fraction of the peak (above ambient), (0, 1).
  double disc_fraction = 0.98;        ///< Search inside this fraction of the outline radius, (0, 1].
  double min_peak = 0;                ///< A peak below this (ambient-subtracted, luminance) is "no highlight".
  double min_peak_to_median = 8;      ///< ... or below this multiple of the disc's median (> 1).

  Status Check() const;
};

/// The highlight of one frame on one mirror sphere.
struct Highlight {
  bool found = false;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();  ///< Sub-pixel centroid, px.
  double peak = 0;                                  ///< Brightest luminance in the blob, ambient subtracted.
  int pixels = 0;                                   ///< Pixels in the blob.
  /// The blob's core is clipped (a quarter of the blob or more): its centroid is the unweighted one
  /// of the clipped pixels.
  bool saturated = false;
  int clipped_pixels = 0;  ///< Pixels at the clip level connected to the peak (0: the peak is not clipped).
  std::string message;     ///< Why none was found.
};

/// Finds the highlight on `sphere` in a linear frame (CV_16UC3/CV_16UC1/CV_32F), `ambient`
/// (same type, may be empty) subtracted: the intensity-weighted centroid of the connected blob
/// above threshold_fraction of the peak, or, when a quarter of that blob or more is clipped, the
/// unweighted centroid of the clipped pixels connected to the peak (`saturated`).
Highlight FindHighlight(const cv::Mat& frame, const cv::Mat& ambient, const DetectedSphere& sphere,
                        const HighlightOptions& options);

/// One frame of the view: which light it shows.
struct CalibrationFrame {
  int channel = -1;   ///< Controller channel (or hand-held index) of the light; -1: the frame's index.
  std::string image;  ///< File name, for lights.lp and messages.
};

/// Loads frame `index` as a linear image (CV_16UC3 B, G, R or CV_16UC1), e.g. DecodeImage's output.
using FrameLoader = std::function<StatusOr<cv::Mat>(int index)>;

/// A view's highlight frames (a session's, `[capture] highlight_shutter`): each light again at a
/// much shorter exposure, so that the mirror spheres' highlights do not clip (a clipped blob's
/// centroid is off the specular point by up to 0.1 px, which puts a triangulated light several
/// per cent of its distance off; docs/light-calibration.md). When given, the highlights are found
/// in these, and the spheres and the matte fit still use the lit frames. A light whose highlight
/// frame shows fewer highlights than its lit frame takes them from the lit frame (flag
/// "highlight_frame_dark", and a warning).
struct HighlightFrames {
  FrameLoader load;  ///< Frame i's highlight frame: the same light as frames[i], same size and type.
  cv::Mat ambient;   ///< The ambient highlight frame (all lights off, the same shutter), or empty.
};

/// Every knob of the calibration; Check() names a bad field.
struct LightCalibrationOptions {
  SphereDetectionOptions spheres;  ///< Detection (counts, hints, physical radii).
  HighlightOptions highlight;      ///< Highlight finding.
  bool orthographic = false;       ///< Ignore the intrinsics: view rays all +z (e.g. the UW set).
  double min_lit_cosine = 0.1;  ///< Matte fit: pixels whose n . l is at least this (lit, off the terminator), [0, 1).
  double matte_disc_fraction = 0.95;  ///< Matte fit: pixels inside this fraction of the outline, (0, 1].
  double huber_k = 1.345;             ///< Matte fit: Huber threshold in robust sigmas (> 0).
  int irls_iterations = 10;           ///< Matte fit: IRLS iterations (>= 1).
  /// Matte fit direction: true fits the direction on the matte sphere too (the mirror's direction
  /// seeds it; right for near lights, whose direction differs from sphere to sphere); false keeps
  /// the mirror's direction and fits only the intensity.
  bool refine_direction_on_matte = true;
  /// Nominal light distance from the mirror sphere, m (0: none). When > 0 and the sphere's 3D centre
  /// is known, the direction is re-aimed from the highlight's surface point to the sphere's centre
  /// (removes the parallax of the highlight's offset, up to 1.4 degrees for a 25 mm ball at 0.5 m).
  double nominal_light_distance_m = 0;
  double max_sphere_disagreement_deg = 3;           ///< Warn when two spheres' directions differ more (> 0).
  std::vector<Eigen::Vector3d> nominal_directions;  ///< Per frame (camera frame, toward the light), or empty.
  double max_nominal_deviation_deg = 5;             ///< Warn when a direction is farther from its nominal one (> 0).

  Status Check() const;
};

/// What one mirror sphere says about one light.
struct MirrorObservation {
  int sphere = 0;  ///< Index into LightCalibrationResult::spheres.spheres.
  Highlight highlight;
  Eigen::Vector3d direction = Eigen::Vector3d::Zero();  ///< Unit, camera frame, toward the light.
  std::optional<Eigen::Vector3d> surface_point_in_cam;  ///< Reflection point, m (sphere's 3D centre known).
  bool valid = false;
};

/// One calibrated light.
struct CalibratedLight {
  int index = 0;      ///< Frame index in the view.
  int channel = -1;   ///< Light channel.
  std::string image;  ///< Frame file name.
  /// Unit direction toward the light, camera frame: the mean of the mirror spheres' directions
  /// (normalised), or the matte direction when no mirror saw the light.
  Eigen::Vector3d direction = Eigen::Vector3d::Zero();
  std::vector<MirrorObservation> mirrors;
  std::optional<Eigen::Vector3d> position_in_cam;  ///< Near light, m (>= 2 mirror spheres of known size).
  double position_residual_m = 0;                  ///< RMS distance from the position to the reflected rays.
  /// Relative intensity: the matte sphere's fitted irradiance (luminance), divided by the mean over
  /// the view's lights (mean = 1). 0 when there is no matte sphere.
  double intensity = 0;
  Eigen::Vector3d color_rgb = Eigen::Vector3d::Ones();  ///< Per channel R, G, B over the luminance (mean 1).
  /// Radiant intensity relative to the mean (intensity * d^2 / mean(intensity * d^2), d the light's
  /// distance to the matte centre) when the position and the matte centre are known, else 0.
  double radiant_intensity = 0;
  std::optional<Eigen::Vector3d> matte_direction;  ///< Direction fitted on the matte sphere.
  double matte_mirror_angle_deg = 0;               ///< Angle between the matte and the mirror direction.
  double matte_residual = 0;  ///< RMS relative residual of the Lambertian fit (over its fit's inliers).
  int matte_pixels = 0;       ///< Pixels used by the matte fit.
  std::vector<std::string>
      flags;  ///< e.g. "no_highlight", "saturated", "spheres_disagree", "off_nominal", "highlight_frame_dark".
  bool usable = false;  ///< A direction was found.
};

/// The outcome of a view's calibration.
struct LightCalibrationResult {
  SphereDetectionResult spheres;
  std::vector<CalibratedLight> lights;  ///< In frame order.
  bool perspective = false;             ///< Whether intrinsics were used.
  bool highlight_frames = false;        ///< Whether the highlights came from highlight frames.
  std::vector<std::string> warnings;
  std::string message;
  int lights_calibrated = 0;  ///< Lights with a direction.
  double mean_matte_residual = 0;
  double seconds = 0;

  /// Spheres found and every light has a direction.
  bool usable() const { return usable_; }
  bool usable_ = false;
};

/// Calibrates the lights of one view: ViewStats over the frames (one at a time through `load`),
/// sphere detection, then per frame highlight, direction and intensity. `frames` names each
/// frame's light (size = frame count). `ambient`: the all-lights-off frame or empty. `intrinsics`
/// null (or options.orthographic): orthographic mode. `highlights` (may be null): find the
/// highlights in these instead. InvalidInput for bad options or frames; a result that is not
/// usable() when the spheres are not found or some light has no direction.
StatusOr<LightCalibrationResult> CalibrateLights(const std::vector<CalibrationFrame>& frames, const FrameLoader& load,
                                                 const cv::Mat& ambient, const CameraIntrinsics* intrinsics,
                                                 const LightCalibrationOptions& options, int view = 0,
                                                 const HighlightFrames* highlights = nullptr);

/// The same from sphere detection already done (e.g. with fixed hints, or one detection for several views).
StatusOr<LightCalibrationResult> CalibrateLightsWithSpheres(const std::vector<CalibrationFrame>& frames,
                                                            const FrameLoader& load, const cv::Mat& ambient,
                                                            const CameraIntrinsics* intrinsics,
                                                            const SphereDetectionResult& spheres,
                                                            const LightCalibrationOptions& options,
                                                            const HighlightFrames* highlights = nullptr);

/// calib/lights.json: {"frame": kLightsFrameName (lights/lights.h), "lights": [...]}
/// with per light direction, intensity [r, g, b] (relative irradiance at the matte sphere, or the
/// radiant intensity for near lights), position, image, and the calibration's own fields
/// (channel, color, residuals, highlights, flags), which ReadLightsJson ignores.
Json LightsCalibrationToJson(const LightCalibrationResult& result);
/// calib/spheres.json.
Json SpheresToJson(const SphereDetectionResult& spheres);
/// The RTI light-positions text: the count, then `image x y z` per light, directions converted
/// to x right, y up, z toward the viewer (ToYUpZTowardViewer).
std::string LightsToLp(const LightCalibrationResult& result);

/// Writes dir/lights.json, dir/spheres.json and dir/lights.lp, each atomically.
Status WriteLightCalibration(const std::filesystem::path& dir, const LightCalibrationResult& result);

}  // namespace m23
