// Light calibration of a stored session (`merge23d calibrate SESSION`): per view, the spheres are
// detected over the view's frames and every light's direction and intensity measured
// (capture/calibration), with the rig profile's sphere settings and nominal LED geometry. Writes
// SESSION/calib/<view>/{lights.json, spheres.json, lights.lp}, a copy of the first view's at
// SESSION/calib/, and calib/calibration.json (per view statistics and, for a virtual-rig session,
// the errors against its truth).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "capture/calibration/light_calibration.h"
#include "capture/rig_config.h"
#include "capture/session/session.h"
#include "core/json.h"

namespace m23 {

/// One view's calibration.
struct ViewCalibration {
  std::string view;  ///< The view's name.
  LightCalibrationResult result;
  /// Against SESSION/truth/scene.json when present: per light the direction error (degrees, at
  /// the mirror sphere's centre) and the relative intensity error (vs the irradiance at the
  /// matte sphere's centre, both normalised to mean 1), with their means and maxima.
  Json truth_errors;
};

/// What CalibrateSession did.
struct SessionCalibrationResult {
  std::vector<ViewCalibration> views;
  std::vector<std::string> warnings;  ///< Views that disagree, spheres that disagree, off-nominal lights.
  std::string message;
  double seconds = 0;
  bool usable() const;
  Json ToJson() const;
};

/// The calibration options a rig profile implies: sphere counts, radii, hints, warning limits.
LightCalibrationOptions CalibrationOptionsFor(const RigConfig& rig);

/// Calibrates every view of `session` and writes SESSION/calib/. InvalidInput for a session
/// without lit frames; a result that is not usable() when a view's spheres or lights are not found.
/// `calib_dir`: where to write (default SESSION/calib).
StatusOr<SessionCalibrationResult> CalibrateSession(const Session& session, const RigConfig& rig,
                                                    const std::filesystem::path& calib_dir = {});

/// Errors of a view's calibration against a virtual scene's truth (SESSION/truth/scene.json).
/// `view_lights_json`, when it exists, replaces the scene's lights with that view's own (a
/// hand-held flash held somewhere else for each exposure).
StatusOr<Json> CompareWithTruth(const LightCalibrationResult& result, const std::filesystem::path& scene_json,
                                const std::filesystem::path& view_lights_json = {});

}  // namespace m23
