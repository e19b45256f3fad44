// The devices a rig profile names, ready to open: one place for the capture job and the rig
// doctor, and the one place where the virtual rig meets the real rig's code (besides the profile's
// `[virtual]` table, which capture/virtual reads). On a virtual rig its simulated firmware and
// virtual camera are started in a working folder of their own and the device options point at
// them (its turntable is the firmware's stepper, like a real rig's), its pins can be observed and
// its scene's truth written; on a real rig the options are the profile's as they are.
#pragma once

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "capture/rig_config.h"
#include "capture/session/sequencer.h"
#include "capture/virtual/virtual_rig.h"
#include "core/geometry.h"
#include "core/status.h"
#include "drivers/camera/camera.h"
#include "drivers/light/light_controller.h"

namespace m23 {

/// What starting a virtual rig needs beyond its profile (ignored on a real rig).
struct RigDeviceOptions {
  /// The profile's file: the virtual camera's render command reads `[virtual]` from it.
  std::filesystem::path rig_file;
  /// The executable whose `rig render-shot` draws each exposure (normally merge23d itself).
  std::filesystem::path render_executable;
  std::string firmware_elf;  ///< The firmware ELF (empty: the one built).
  double sim_speed = 1.0;    ///< Simulated seconds per second of the firmware.
};

class RigDevices {
 public:
  /// On a virtual rig, starts it in `merge23d-virtual-rig-<pid>-*` under the temporary folder,
  /// after removing the folders of virtual rigs whose process is gone (a capture killed with -9
  /// leaves its folder). Errors are the virtual rig's, naming what is missing.
  static StatusOr<std::unique_ptr<RigDevices>> Prepare(const RigConfig& rig, const RigDeviceOptions& options);
  ~RigDevices();  // stops the virtual rig (its LEDs go dark with it), then removes its folder
  RigDevices(const RigDevices&) = delete;
  RigDevices& operator=(const RigDevices&) = delete;

  const CameraOptions& camera() const { return camera_; }
  const LightControllerOptions& controller() const { return controller_; }
  bool is_virtual() const { return virtual_rig_ != nullptr; }
  /// The turntable's position counted on the simulated pins, steps; nullopt on a real rig.
  std::optional<int64_t> SimulatedTurntableSteps() const;
  /// What the rig says of itself, for the log: where the virtual rig's firmware and camera are.
  std::string Description() const;
  /// Whether `channel`'s output pin is high, where the rig lets us see its pins (the simulated
  /// firmware's): Ok, or DeviceError quoting the pins' state. Nullopt on a real rig.
  std::optional<Status> CheckPinHigh(int channel) const;
  /// The virtual scene's truth (light directions and intensities, object pose, normals) into
  /// `session_dir`/truth, for evaluation; with a hand-held flash also each view's lights where the
  /// frames say the flash was (truth/views/<v>/lights.json). Ok and nothing written on a real rig.
  Status WriteTruth(const std::filesystem::path& session_dir) const;

 private:
  RigDevices() = default;
  CameraOptions camera_;
  LightControllerOptions controller_;
  std::optional<virtual_rig::VirtualSceneOptions> scene_;  ///< The virtual rig's scene.
  std::filesystem::path work_dir_;                         ///< The virtual rig's folder (empty on a real rig).
  std::unique_ptr<virtual_rig::VirtualRig> virtual_rig_;
};

/// Each view's nominal object pose, as the session records it for rig-tied alignment: on the
/// virtual rig the scene's object at each view's turntable step; empty on a real rig (the object's
/// place on the table is what tied alignment finds).
std::vector<Rigid3d> NominalViewPoses(const RigConfig& rig);

/// What turns the object between views: the profile's turntable (`[stage]`, on `lights` for kind
/// "controller"), homed before the first view and moved to each view's angle; or, with
/// `[stage] kind = "none"`, the operator, prompted on `out` (a single view: nothing).
StatusOr<std::unique_ptr<Stage>> OpenViewStage(const RigConfig& rig, LightController* lights, std::istream& in,
                                               std::ostream& out);

}  // namespace m23
