// The light model shared by capture and reconstruction: how a light is fired, light sets for
// photometric stereo, and the readers of every light file we accept.
//
// All directions are returned in our convention (core/conventions.h): unit vectors in the camera
// frame (x right, y down, z forward) pointing from the surface toward the light. Files written in
// x right, y up, z toward the viewer are converted on import by FromYUpZTowardViewer, and only
// there:
//  - our `lights.json`: camera frame already (its "frame" field must say so), no conversion;
//  - RTI `.lp` files: y up, z toward the viewer, converted;
//  - count-then-vectors text files (the UW set's `lights.txt`): y up, z toward the viewer, converted;
//  - DiLiGenT `light_directions.txt` (+ `light_intensities.txt`): y up, z toward the viewer, converted.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "core/geometry.h"
#include "core/json.h"
#include "core/status.h"

namespace m23 {

/// Name written into (and required in) the "frame" field of our lights.json.
inline constexpr const char* kLightsFrameName = "opencv_camera: x right, y down, z forward; toward the light";

/// How a light is fired.
enum class LightKind {
  kLed,       ///< "led": LightController::Light(channel) before the exposure, off after it.
  kFlash,     ///< "flash": LightController::Arm(channel); the camera's X-sync contact fires it.
  kHandheld,  ///< "handheld": no controller; the operator places and fires it.
};

/// "led", "flash", "handheld".
const char* LightKindName(LightKind kind);
/// Parses a kind name; "xsync" is accepted for "flash". InvalidInput listing the names otherwise.
StatusOr<LightKind> ParseLightKind(const std::string& name);

/// One light of a rig and of the sessions it takes: which it is, how it is fired, and where the
/// rig's geometry says it is. Read from the rig profile (capture/rig_config.h), recorded in
/// session.json at capture time, and what calibration and photometric stereo start from. What
/// calibration measures of it is a `Light` (below).
struct LightInfo {
  /// Controller channel (>= 0); for hand-held lights the index of the exposure.
  int channel = 0;
  std::string name;  ///< e.g. "led05"; unique in the session.
  LightKind kind = LightKind::kLed;
  /// Nominal direction (unit, from the object centre toward the light, camera frame) when the rig
  /// knows it, e.g. from the ring geometry.
  std::optional<Eigen::Vector3d> nominal_direction;
  /// Nominal position (camera frame, m) when the rig knows it: the near-light model's distance.
  std::optional<Eigen::Vector3d> nominal_position;

  bool operator==(const LightInfo&) const = default;
};

/// One light of a capture, as measured (or as a light file gives it).
struct Light {
  /// Unit vector from the surface toward the light, camera frame. For a near light, the direction
  /// from the scene centre; per-pixel directions come from `position`.
  Eigen::Vector3d direction = Eigen::Vector3d(0, 0, -1);
  /// Relative intensity per colour channel, in R, G, B order (> 0). For a near light, the radiant
  /// intensity: the irradiance at distance d is intensity / d^2 (d in the unit of `position`).
  Eigen::Vector3d intensity_rgb = Eigen::Vector3d::Ones();
  /// Position of the light in the camera frame (same unit as the depth estimate), when known.
  std::optional<Eigen::Vector3d> position;
  /// Image file named by the light file (RTI .lp), else empty.
  std::string image;
};

/// The lights of one capture, in image order.
struct LightSet {
  std::vector<Light> lights;
  /// Where they were read from (for messages).
  std::string source;

  int size() const { return static_cast<int>(lights.size()); }
  /// True when every light has a position (near-light model possible).
  bool HasPositions() const;
};

/// The near-light model, in one place (docs/light-calibration.md): a light's radiant intensity
/// from the irradiance `irradiance` it gives at `at` (a matte sphere's centre) from `position`,
/// by the inverse-square law.
inline double RadiantIntensity(double irradiance, const Eigen::Vector3d& position, const Eigen::Vector3d& at) {
  return irradiance * (position - at).squaredNorm();
}

/// Places a near light on its calibrated ray: from `ray_origin` (the mirror sphere's centre,
/// where its direction was measured) along `light->direction`, `distance` away. Its intensity
/// (measured at `measured_at`) becomes radiant intensity (RadiantIntensity, per channel) and its
/// direction is re-taken from `scene_centre`.
void PlaceNearLight(const Eigen::Vector3d& ray_origin, double distance, const Eigen::Vector3d& measured_at,
                    const Eigen::Vector3d& scene_centre, Light* light);

/// Reads a light file, choosing the format by name: `*.json` (ours), `*.lp` (RTI), a file named
/// `light_directions.txt` (DiLiGenT; `light_intensities.txt` beside it is read when present),
/// any other text file as a count followed by that many unit vectors (UW). Errors name the file and
/// line and say what was expected.
StatusOr<LightSet> ReadLightFile(const std::filesystem::path& path);

/// Our lights.json: {"frame": kLightsFrameName, "lights": [{"direction": [x, y, z],
/// "intensity": [r, g, b] (optional), "position": [x, y, z] (optional), "image": "..." (optional)}]}.
StatusOr<LightSet> ReadLightsJson(const std::filesystem::path& path);
Json LightsToJson(const LightSet& lights);
Status WriteLightsJson(const std::filesystem::path& path, const LightSet& lights);

/// RTI light-positions file: a count, then per line `image x y z` (y up, z toward the viewer).
StatusOr<LightSet> ReadRtiLp(const std::filesystem::path& path);

/// A count on the first line, then that many lines of `x y z` (y up, z toward the viewer).
StatusOr<LightSet> ReadCountedDirections(const std::filesystem::path& path);

/// DiLiGenT: one `x y z` per line (y up, z toward the viewer), and optionally one `r g b` per line.
StatusOr<LightSet> ReadDiligent(const std::filesystem::path& directions, const std::filesystem::path& intensities = {});

}  // namespace m23
