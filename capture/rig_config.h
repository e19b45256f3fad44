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
#include "core/options.h"
#include "core/status.h"
#include "drivers/camera/camera.h"
#include "drivers/light/light_controller.h"
#include "drivers/stage/turntable.h"
#include "image/decode.h"
#include "lights/lights.h"

namespace m23 {

/// `[capture]`: how a session is taken. The scalars are its table; `Check()` adds the checks
/// across fields (one name per view, names that are folder names).
struct CaptureSettings {
  int views = 1;                        ///< Turntable positions (>= 1).
  std::vector<std::string> view_names;  ///< Optional names (one per view); default "v00", "v01", ...
  bool ambient_frame = true;            ///< An ambient (all-off) frame per view.
  FrameCheckOptions frames;             ///< The frame checks: `frame_retries`, `min_lit_over_ambient`, ...
  int handheld_interval_ms = 0;         ///< Hand-held mode: wait this long between exposures; 0 prompts instead.
  double expected_frame_mb = 8;         ///< Size of one frame on disk, MB (for the free-space check; > 0).
  /// Each LED again at this shutter after a view's lit frames (CapturePlan::highlight_shutter),
  /// e.g. "1/8000"; empty: none.
  std::string highlight_shutter;

  Status Check() const;
  template <typename Self, typename Visit>
  static void Fields(Self& self, Visit&& visit) {
    visit("views", self.views, Opt().AtLeast(1).Help("turntable positions"));
    visit("view_names", self.view_names, Opt().Help("one folder name per view"));
    visit("ambient_frame", self.ambient_frame, Opt().Help("an ambient (all lights off) frame per view"));
    visit("frames", self.frames, Opt().Runtime());  // FrameCheckOptions' keys, in this same table
    visit("handheld_interval_ms", self.handheld_interval_ms,
          Opt().AtLeast(0).Help("hand-held mode: ms between exposures (0 prompts)"));
    visit("expected_frame_mb", self.expected_frame_mb, Opt().Above(0).Help("one frame on disk, MB"));
    visit("highlight_shutter", self.highlight_shutter,
          Opt().Help("each LED again at this shutter for unclipped mirror highlights, e.g. \"1/8000\" (empty: none)"));
  }
};

/// `[spheres]`: what calibration should find in the frame. The scalars are its table; `Check()`
/// adds max_radius_px > min_radius_px. `[[spheres.hint]]` is read beside it.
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

  Status Check() const;
  template <typename Self, typename Visit>
  static void Fields(Self& self, Visit&& visit) {
    visit("mirror_count", self.mirror_count, Opt().AtLeast(0).Help("mirror (chrome) spheres in the frame"));
    visit("matte_count", self.matte_count, Opt().AtLeast(0).Help("matte (white) spheres in the frame"));
    visit("mirror_radius_m", self.mirror_radius_m, Opt().AtLeast(0).Help("mirror spheres' radius, m (0: unknown)"));
    visit("matte_radius_m", self.matte_radius_m, Opt().AtLeast(0).Help("matte spheres' radius, m (0: unknown)"));
    visit("min_radius_px", self.min_radius_px, Opt().Above(0).Help("smallest outline radius to look for, px"));
    visit("max_radius_px", self.max_radius_px, Opt().Above(0).Help("largest outline radius, px (> min_radius_px)"));
    visit("disagreement_warn_deg", self.disagreement_warn_deg,
          Opt().Above(0).Help("flag a light whose spheres disagree by more, degrees"));
    visit("nominal_deviation_warn_deg", self.nominal_deviation_warn_deg,
          Opt().Above(0).Help("flag a light this far from its nominal direction, degrees"));
    visit("hints", self.hints, Opt().Runtime());  // `[[spheres.hint]]`, read beside the table
  }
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
  /// `[lights] trigger_channel`, hand-held mode: the controller channel the flash's sync cord hangs
  /// on, armed before each exposure so that the camera's X-sync contact fires it; -1: the camera
  /// fires the flash itself.
  int handheld_trigger_channel = -1;
  LightControllerOptions controller;           ///< `[lights.controller]`.
  std::vector<LightInfo> lights;               ///< In capture order, as each session records them.
  CaptureSettings capture;                     ///< `[capture]`.
  TurntableOptions stage;                      ///< `[stage]`: what turns the object between views.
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
