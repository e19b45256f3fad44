// One exposure of the virtual rig, written as the camera would write it: what the virtual
// camera's render command does for each shot (docs/virtual-rig.md).
//
// State. The rig's state lives in files of the rig's directory, rewritten atomically by their
// owners: `lights.state` by the firmware simulator (LightSim's status file: "led=5 mask=0x20
// ..."), `stage.state` by the virtual turntable ("view=1"). A shot reads both at the moment of
// the exposure, so it shows the LED the firmware's pins light, and darkness when none is lit.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>

#include "capture/virtual/scene.h"
#include "core/status.h"

namespace m23::virtual_rig {

/// What the rig looks like at the moment of an exposure.
struct RigState {
  int view = 0;           ///< Turntable position.
  uint64_t lit_mask = 0;  ///< LEDs lit now (bit i = channel i).
};

/// The lit channels of a firmware simulator's state line ("led=5 mask=0x20 ..."): its mask field.
/// InvalidInput quoting the line when there is none.
StatusOr<uint64_t> ParseLitMask(const std::string& state_line);

/// Reads `dir`/lights.state and `dir`/stage.state. A missing stage.state is view 0; a missing or
/// unreadable lights.state is an error (the firmware simulator is not running).
StatusOr<RigState> ReadRigState(const std::filesystem::path& dir);
/// Writes `dir`/stage.state atomically.
Status WriteStageState(const std::filesystem::path& dir, int view);

/// One shot to render.
struct ShotRequest {
  RigState state;
  double exposure_s = 1.0 / 60;  ///< Exposure time, s (> 0).
  double iso = 100;              ///< ISO speed; the sensor gain scales with iso / 100 (> 0).
  uint64_t shot = 1;             ///< Shot number (seeds the noise).
  bool raw = true;               ///< Write `<stem>.dng` (LinearRaw, the sensor's counts).
  bool jpeg = false;             ///< Write `<stem>.jpg` (8-bit, sRGB tone curve).
  bool png = false;              ///< Also write `<stem>.png` (the JPEG's pixels, lossless; for looking at).
};

/// Parses a shutter speed as cameras name it: "1/60", "0.5", "2", "2s", "0.0080s". InvalidInput
/// naming the value otherwise.
StatusOr<double> ParseShutterSpeed(const std::string& value);

/// Builds a ShotRequest from the virtual camera's environment (M23_VCAM_SHOT, M23_VCAM_RAW,
/// M23_VCAM_JPEG, M23_VCAM_SHUTTERSPEED, M23_VCAM_ISO) and the state files of `rig_dir`.
StatusOr<ShotRequest> ShotRequestFromEnvironment(const std::map<std::string, std::string>& env,
                                                 const std::filesystem::path& rig_dir);

/// Renders the shot and writes its files into `out_dir` as `<stem>.dng` / `<stem>.jpg`.
Status WriteShot(const VirtualScene& scene, const ShotRequest& request, const std::filesystem::path& out_dir,
                 const std::string& stem);

}  // namespace m23::virtual_rig
