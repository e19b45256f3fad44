// The virtual rig's hardware: the light controller's real firmware running in simavr (its UART on
// a pty, its pins written to `lights.state`: the LEDs and the turntable's stepper, whose pulses
// the simulator counts), and the virtual camera's root directory whose render command draws each
// exposure from the scene (shot.h) with the object where those pulses turned it.
//
// Everything above the drivers talks to it through the real drivers: OpenLightController on
// light_port(), OpenCamera with camera_options(). Nothing else can tell it from a real rig.
#pragma once

#include <filesystem>
#include <memory>
#include <string>

#include "core/status.h"
#include "drivers/camera/camera.h"

namespace m23::virtual_rig {

inline constexpr double kMinSimSpeed = 0.1;
inline constexpr double kMaxSimSpeed = 4.0;

/// Ok when `sim_speed` is in [kMinSimSpeed, kMaxSimSpeed]; else InvalidInput "<owner>: sim_speed: ...".
Status CheckSimSpeed(double sim_speed, const std::string& owner);

struct VirtualRigOptions {
  /// Working directory of the rig: state files, the virtual camera's root (`camera/`). Created.
  std::filesystem::path dir;
  /// The rig config file, handed to the render command (it reads `[virtual]` from it).
  std::filesystem::path rig_file;
  /// The executable whose `rig render-shot` draws each exposure (normally merge23d itself).
  std::filesystem::path render_executable;
  /// The firmware ELF; empty: the one this build made.
  std::string firmware_elf;
  /// Simulated seconds per wall-clock second of the firmware (1 = real time), in
  /// [kMinSimSpeed, kMaxSimSpeed]: much slower and the host's timeouts fire before the firmware
  /// answers; much faster and the firmware's own limits (the comms watchdog, the longest on-time)
  /// cut exposures short.
  double sim_speed = 1.0;
  /// Simulated time the virtual camera takes per capture, ms (camera.conf capture_ms).
  int capture_ms = 0;
  /// The simulated turntable: motor steps per turn, and where it stands at power-up (steps from
  /// its home switch).
  int64_t turntable_steps_per_rev = 3200;
  int64_t turntable_start_steps = 0;
  /// The camera's X-sync contact is wired to the controller (xsync mode, a hand-held flash on a
  /// channel): every exposure closes it (ExposeWithXSync).
  bool xsync_wired = false;

  Status Check() const;
};

class VirtualRig {
 public:
  /// Starts the firmware simulator and prepares the camera's root. Errors name what is missing
  /// (the firmware ELF, simavr in this build, the render executable).
  static StatusOr<std::unique_ptr<VirtualRig>> Start(const VirtualRigOptions& options);
  ~VirtualRig();  // stops the simulator (its LEDs go dark with it)
  VirtualRig(const VirtualRig&) = delete;
  VirtualRig& operator=(const VirtualRig&) = delete;

  /// The pty the firmware's UART is on.
  const std::string& light_port() const { return light_port_; }
  /// Camera options that open the virtual camera through libgphoto2 (driver, model, port,
  /// camlibs_dir, extra_ports), on top of `base` (timeouts, retries).
  CameraOptions camera_options(const CameraOptions& base) const;
  /// The virtual camera's root directory (docs/camera.md, "Root directory").
  std::filesystem::path camera_root() const { return options_.dir / "camera"; }
  /// The turntable's position now, motor steps from its home switch (the pulses counted).
  int64_t TurntableSteps() const;
  /// The simulator's state line now ("led=5 mask=0x20 ...").
  std::string StateLine() const;

 private:
  VirtualRig() = default;
  struct Impl;
  std::unique_ptr<Impl> impl_;
  VirtualRigOptions options_;
  std::string light_port_;
};

}  // namespace m23::virtual_rig
