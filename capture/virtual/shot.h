// One exposure of the virtual rig, written as the camera would write it: what the virtual
// camera's render command does for each shot (docs/virtual-rig.md).
//
// State. The rig's state is the firmware simulator's status file `lights.state` in the rig's
// directory, rewritten atomically after every pin change ("led=5 mask=0x20 ... stage=400 ..."):
// the LEDs its pins light and the turntable's position counted from its step pulses. A shot reads
// it at the moment of the exposure, so it shows the LED the firmware lights, darkness when none
// is, and the object where the firmware turned it (a lost step or a wrong direction shows).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>

#include "capture/virtual/scene.h"
#include "core/status.h"

namespace m23::virtual_rig {

/// What the rig looks like at the moment of an exposure.
struct RigState {
  int64_t turntable_steps = 0;  ///< The turntable's position, motor steps from its home switch.
  uint64_t lit_mask = 0;        ///< LEDs lit now (bit i = channel i).
  /// Where the hand-held flash was held, when it fired (camera frame, m): known to the shot only.
  std::optional<Eigen::Vector3d> flash_position_m;
};

/// The lit channels of a firmware simulator's state line ("led=5 mask=0x20 ..."): its mask field.
/// InvalidInput quoting the line when there is none.
StatusOr<uint64_t> ParseLitMask(const std::string& state_line);

/// Reads `dir`/lights.state: a missing or unreadable file, or one without `mask=` and `stage=`,
/// is an error (the firmware simulator is not running, or is not ours).
StatusOr<RigState> ReadRigState(const std::filesystem::path& dir);

/// The firmware simulator's status socket in the rig's directory.
inline constexpr char kSimSocketName[] = "lights.sock";
/// An exposure with the camera's X-sync contact wired to the controller: closes the contact
/// through the simulator's socket in `dir`, takes the state while it is closed (the firmware has
/// lit the armed channel: the flash fired), opens it again.
StatusOr<RigState> ExposeWithXSync(const std::filesystem::path& dir);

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

/// Builds a ShotRequest from the virtual camera's environment (M23_VCAM_SHOT, M23_VCAM_RAW,
/// M23_VCAM_JPEG, M23_VCAM_SHUTTERSPEED, M23_VCAM_ISO) and the state of `rig_dir`, taken with the
/// X-sync contact closed when `xsync` (ExposeWithXSync).
StatusOr<ShotRequest> ShotRequestFromEnvironment(const std::map<std::string, std::string>& env,
                                                 const std::filesystem::path& rig_dir, bool xsync = false);

/// The rig state a shot was drawn with, from its DNG's ImageDescription ("merge23d virtual rig:
/// mask=0x20 stage=400", and "flash_m=x,y,z" when the hand-held flash fired): what the firmware's
/// pins said at that exposure, and where the operator held the flash. InvalidInput naming the
/// file when it has none (not a virtual rig's DNG).
StatusOr<RigState> ReadShotState(const std::filesystem::path& dng);

/// Renders the shot and writes its files into `out_dir` as `<stem>.dng` / `<stem>.jpg`; the DNG
/// records the rig state (ReadShotState).
Status WriteShot(const VirtualScene& scene, const ShotRequest& request, const std::filesystem::path& out_dir,
                 const std::string& stem);

}  // namespace m23::virtual_rig
