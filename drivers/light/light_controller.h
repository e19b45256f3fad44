// The rig's lights: an LED ring (or a flash) behind our controller firmware, and the turntable's
// stepper on the same controller (its STAGE_* commands; drivers/stage drives it in degrees).
//
// Every operation is idempotent (retrying after a timeout is safe) and says what happened
// through its Status: Timeout, Disconnected, DeviceError (the firmware's error code, e.g. a
// channel that is too hot), InvalidInput (a channel the controller does not have).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/config.h"
#include "core/options.h"
#include "core/status.h"

namespace m23 {

/// What the controller said in its handshake.
struct LightControllerInfo {
  std::string port;  ///< Where it is connected ("fake" for the fake).
  int protocol_version = 0;
  std::string firmware_version;  ///< "1.0.0"
  int channel_count = 0;
  bool has_flash = false, has_shutter = false, has_xsync = false, has_thermal = false;
  bool has_stage = false;   ///< A turntable stepper with a home switch.
  uint32_t boot_count = 0;  ///< Changes at every reset of the controller.
};

/// State reported by the controller.
struct LightStatus {
  int lit_channel = -1;     ///< -1 when none.
  int armed_channel = -1;   ///< -1 when none.
  uint32_t on_time_ms = 0;  ///< How long the lit channel has been on.
  uint32_t total_on_time_ms = 0;
  uint32_t uptime_ms = 0;
  uint16_t faults = 0;                   ///< Sticky fault bits (firmware/protocol/protocol.h PROTO_FAULT_*).
  std::vector<std::string> fault_names;  ///< The same, readable.
  double heat_fraction = 0;              ///< Thermal budget used by the lit (or last) channel, 1 = spent.
  int hottest_channel = -1;
  double hottest_fraction = 0;
  int resets_seen = 0;  ///< Controller resets this driver detected (and recovered from).
  int64_t resends = 0;  ///< Requests this driver sent again (timeouts, corrupted frames).
};

/// The controller's turntable as its STAGE_STATUS reports it (firmware/stage.h).
struct StageReport {
  bool moving = false;       ///< A move runs.
  bool homing = false;       ///< Homing runs.
  bool homed = false;        ///< Homed since the last reset or motion stopped short.
  bool enabled = false;      ///< The motor driver is on (holding).
  bool home_switch = false;  ///< The home switch is closed now.
  int64_t position_steps = 0;
  int64_t target_steps = 0;
  int speed_sps = 0;             ///< Speed now, steps/s.
  int last_result = 0;           ///< How the last motion ended (PROTO_STAGE_RESULT_*).
  std::string last_result_name;  ///< "done", "homing timed out", "stopped: the host fell silent", ...
  bool at_rest() const { return !moving && !homing; }
  bool last_done() const { return last_result == 1; }
};

/// The stepper's motion settings, written to the controller's working copy (not its EEPROM).
struct StageMotion {
  int steps_per_rev = 3200;
  int max_speed_sps = 1600;
  int accel_sps2 = 3200;
  int home_speed_sps = 400;
  int home_timeout_ms = 20000;
};

class LightController {
 public:
  virtual ~LightController() = default;
  virtual const LightControllerInfo& info() const = 0;
  /// Lights `channel`, every other one off.
  virtual Status Light(int channel) = 0;
  /// Everything off (also disarms).
  virtual Status AllOff() = 0;
  /// Loads `channel` to light while the camera's X-sync contact is closed.
  virtual Status Arm(int channel) = 0;
  /// Pulses the flash trigger for `duration_ms`.
  virtual Status Flash(int duration_ms) = 0;
  /// Pulses the camera's shutter release for `duration_ms`.
  virtual Status Shutter(int duration_ms) = 0;
  virtual StatusOr<LightStatus> GetStatus() = 0;

  // The turntable (InvalidInput when info().has_stage is false). The calls start a motion and
  // return; GetStageStatus() says when it ended and how. The controller refuses a motion while a
  // LED is lit or armed, and lighting while the stage moves (DeviceError INTERLOCK); it stops the
  // motor when the host falls silent for its comms timeout, so poll while waiting.
  virtual Status StageHome() = 0;
  virtual Status StageMove(int64_t target_steps) = 0;
  virtual StatusOr<StageReport> GetStageStatus() = 0;
  virtual Status ConfigureStage(const StageMotion& motion) = 0;
};

struct LightControllerOptions {
  /// `serial` (our firmware on a serial port) or `fake` (in process, for tests).
  std::string kind = "serial";
  /// Serial device; empty: found by usb_vid/usb_pid/serial_number among the ports.
  std::string port;
  int usb_vid = -1;           ///< USB vendor id to find the port by (-1: any).
  int usb_pid = -1;           ///< USB product id (-1: any).
  std::string serial_number;  ///< USB serial number (empty: any).
  int baud = 115200;
  /// After opening, how long to wait for the firmware's boot banner (an Arduino resets when the
  /// port opens and its bootloader takes about 1.5 s), ms; 0 skips the wait.
  int banner_timeout_ms = 2500;
  /// Deadline of one request-reply exchange, ms (> 0).
  int reply_timeout_ms = 200;
  /// Attempts of one request after timeouts or corrupted frames (>= 1).
  int attempts = 4;
  /// While a channel is lit or armed, the driver talks to the controller at least this often so
  /// that its comms watchdog (1 s by default) does not cut the light, ms (> 0; 0 disables).
  int keepalive_ms = 300;
  /// Channels of the fake controller.
  int fake_channels = 32;

  /// Ok, or InvalidInput naming the first field out of its bounds (the table below).
  Status Check() const;
  /// Reads the table's fields from `section` (a rig profile's `[lights.controller]`).
  void ReadConfig(ConfigSection section);
  template <typename Self, typename Visit>
  static void Fields(Self& self, Visit&& visit) {
    visit("kind", self.kind, Opt().OneOf({"serial", "fake"}).Help("our firmware on a serial port, or in process"));
    visit("port", self.port, Opt().Help("serial device; empty: found by usb_vid/usb_pid/serial_number"));
    visit("usb_vid", self.usb_vid, Opt().In(-1, 0xffff).Help("USB vendor id to find the port by (-1: any)"));
    visit("usb_pid", self.usb_pid, Opt().In(-1, 0xffff).Help("USB product id (-1: any)"));
    visit("serial_number", self.serial_number, Opt().Help("USB serial number (empty: any)"));
    visit("baud", self.baud, Opt().AtLeast(1).Help("serial line speed"));
    visit("banner_timeout_ms", self.banner_timeout_ms, Opt().AtLeast(0).Help("wait for the boot banner, ms (0: none)"));
    visit("reply_timeout_ms", self.reply_timeout_ms, Opt().Above(0).Help("deadline of one exchange, ms"));
    visit("attempts", self.attempts, Opt().AtLeast(1).Help("attempts of one request"));
    visit("keepalive_ms", self.keepalive_ms, Opt().AtLeast(0).Help("talk this often while lit, ms (0 disables)"));
    visit("fake_channels", self.fake_channels, Opt().In(1, 64).Help("channels of the fake controller"));
  }
};

/// Opens the controller the options describe and completes the handshake (hello and version
/// check). Errors: no such port, permission denied (with the group to join), nothing answering
/// like our firmware ("wrong device on the port"), firmware too old.
StatusOr<std::unique_ptr<LightController>> OpenLightController(const LightControllerOptions& options);

}  // namespace m23
