// A rig profile (config/*.toml): the camera, the lights, how a session is captured, the spheres
// in the frame, the camera's intrinsics, and for the virtual rig its scene. One TOML table per
// option struct; every field named in errors as file:line:col and `table.field`
// (docs/rig-config.md).
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "capture/calibration/spheres.h"
#include "capture/session/sequencer.h"
#include "capture/session/session.h"
#include "capture/virtual/scene.h"
#include "core/camera.h"
#include "core/status.h"
#include "drivers/camera/camera.h"
#include "drivers/light/light_controller.h"
#include "image/decode.h"
#include "lights/lights.h"

namespace m23 {

/// `[capture]`: how a session is taken.
struct CaptureSettings {
  int views = 1;                        ///< Turntable positions (>= 1).
  std::vector<std::string> view_names;  ///< Optional names (one per view); default "v00", "v01", ...
  bool ambient_frame = true;            ///< An ambient (all-off) frame per view.
  FrameCheckOptions frames;             ///< The frame checks: `frame_retries`, `min_lit_over_ambient`, ...
  int handheld_interval_ms = 0;         ///< Hand-held mode: wait this long between exposures; 0 prompts instead.
  double expected_frame_mb = 8;         ///< Size of one frame on disk, MB (for the free-space check; > 0).
};

/// `[spheres]`: what calibration should find in the frame.
struct SphereSettings {
  int mirror_count = 1;              ///< Mirror (chrome) spheres in the frame (>= 0).
  int matte_count = 1;               ///< Matte (white) spheres (>= 0).
  double mirror_radius_m = 0;        ///< Physical radius of the mirror spheres, m (0: unknown, directions only).
  double matte_radius_m = 0;         ///< ... of the matte spheres.
  double min_radius_px = 8;          ///< Smallest sphere outline radius to look for, px (> 0).
  double max_radius_px = 400;        ///< Largest, px (> min_radius_px).
  double disagreement_warn_deg = 2;  ///< Flag a light whose spheres' directions disagree by more, degrees (> 0).
  /// Flag a light whose calibrated direction is further than this from the rig's nominal one,
  /// degrees (> 0): the ring's geometry is only nominal, so this is looser than the spheres'.
  double nominal_deviation_warn_deg = 5;
  std::vector<SphereHint> hints;  ///< `[[spheres.hint]]`: kind, center_px, radius_px, fixed.
};

/// A whole rig profile.
struct RigConfig {
  std::filesystem::path source;  ///< The file it was read from.
  std::string text;              ///< Its text, copied into each session as rig.toml.
  std::string name;              ///< `[rig] name`.
  bool is_virtual = false;       ///< `[rig] virtual`: run on the virtual rig (simulated firmware, virtual camera).
  CameraOptions camera;          ///< `[camera]`.
  /// `[camera.settings]`, sorted by name (the order they are applied in): logical names (iso, shutter, aperture,
  /// image_format, capture_target) or widget names, with the values to set before the first frame.
  std::vector<std::pair<std::string, std::string>> camera_settings;
  LightKind light_mode = LightKind::kLed;  ///< `[lights] mode`: "led", "xsync" (kFlash) or "handheld".
  double object_distance_m = 0.6;  ///< `[lights] object_distance_m` (virtual: the scene's): lens to object centre, m.
  bool use_controller = true;      ///< False in hand-held mode without `[lights.controller]`.
  LightControllerOptions controller;           ///< `[lights.controller]`.
  std::vector<LightInfo> lights;               ///< In capture order, as each session records them.
  CaptureSettings capture;                     ///< `[capture]`.
  SphereSettings spheres;                      ///< `[spheres]`.
  std::optional<CameraIntrinsics> intrinsics;  ///< `[intrinsics]`, when given.
  /// `[virtual]`, parsed by capture/virtual: present exactly on a virtual rig (`is_virtual`), whose
  /// scene stands in for the hardware (its rings, distance and camera are the rig's).
  std::optional<virtual_rig::VirtualSceneOptions> virtual_scene;
};

/// The session's lights with their nominal geometry, as session.json records them; a session
/// written before the nominal positions were recorded there (2026-12) takes them from its rig
/// profile `rig`, matched by channel.
std::vector<LightInfo> SessionLights(const Session& session, const RigConfig& rig);

/// Reads and validates a rig profile. InvalidInput naming the file, line and field.
StatusOr<RigConfig> LoadRigConfig(const std::filesystem::path& path);
/// The same from text (`source` names it in errors).
StatusOr<RigConfig> ParseRigConfig(const std::string& text, const std::string& source);

}  // namespace m23
