// The turntable that turns the object between views: a stepper on our light controller
// (firmware/stage.h) driven in degrees, or an in-process fake.
//
//   TurntableOptions options;                 // the rig profile's [stage] table
//   M23_ASSIGN_OR_RETURN(auto table, OpenTurntable(options, controller));
//   M23_RETURN_IF_ERROR(table->Home());       // blocks until homed, or says why not
//   M23_ASSIGN_OR_RETURN(TurntablePosition at, table->MoveTo(45));
//
// Moves are absolute, in degrees from the home switch, and end on a whole motor step: MoveTo
// returns where the stage stands by the controller's step count. While it waits, the driver polls
// the controller (which also feeds its comms watchdog: a host that dies mid-move stops the motor).
// Errors name the device and what happened: a homing timeout, a move stopped short (and where),
// a move refused while a LED is lit, a move that overran its deadline (the motor is stopped).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/config.h"
#include "core/options.h"
#include "core/status.h"
#include "drivers/light/light_controller.h"

namespace m23 {

/// `[stage]` of a rig profile: what turns the object between views.
struct TurntableOptions {
  /// "none": an operator turns the object (the capture prompts); "controller": the stepper on the
  /// light controller; "fake": in process, for tests.
  std::string kind = "none";
  int steps_per_rev = 3200;      ///< Motor steps per turn of the table (a 200-step motor at 16 microsteps).
  double max_speed_deg_s = 90;   ///< Cruise speed, degrees/s.
  double accel_deg_s2 = 180;     ///< Acceleration and deceleration, degrees/s^2.
  double home_speed_deg_s = 30;  ///< Speed while seeking the home switch, degrees/s.
  double home_timeout_s = 20;    ///< Longest homing, s.
  double move_margin_s = 5;      ///< A move may take this much longer than its trapezoid, s.
  int poll_ms = 50;              ///< Status polls while waiting, ms (well inside the comms timeout).
  bool home_at_start = true;     ///< Home before the first view of every capture run.

  Status Check() const;
  void ReadConfig(ConfigSection section);
  template <typename Self, typename Visit>
  static void Fields(Self& self, Visit&& visit) {
    visit("kind", self.kind, Opt().OneOf({"none", "controller", "fake"}).Help("what turns the object"));
    visit("steps_per_rev", self.steps_per_rev, Opt().In(8, 1000000).Help("motor steps per turn of the table"));
    visit("max_speed_deg_s", self.max_speed_deg_s, Opt().Above(0).Help("cruise speed, degrees/s"));
    visit("accel_deg_s2", self.accel_deg_s2, Opt().Above(0).Help("acceleration, degrees/s^2"));
    visit("home_speed_deg_s", self.home_speed_deg_s, Opt().Above(0).Help("homing speed, degrees/s"));
    visit("home_timeout_s", self.home_timeout_s, Opt().In(0.1, 600).Help("longest homing, s"));
    visit("move_margin_s", self.move_margin_s, Opt().AtLeast(0).Help("a move's deadline beyond its trapezoid, s"));
    visit("poll_ms", self.poll_ms, Opt().In(5, 500).Help("status polls while waiting, ms"));
    visit("home_at_start", self.home_at_start, Opt().Help("home before the first view of a capture run"));
  }

  /// The controller's settings for these options (steps/s from degrees/s), each checked against
  /// the firmware's ranges: InvalidInput naming the field otherwise.
  StatusOr<StageMotion> Motion() const;
  /// Motor steps of an angle (rounded to the nearest step).
  int64_t StepsOf(double angle_deg) const;
  /// Degrees of a step count.
  double DegreesOf(int64_t steps) const;
  /// The stops of `views` evenly spaced views, view 0 at the home switch, each on a whole step.
  std::vector<double> ViewAngles(int views) const;
};

/// Where the turntable stands.
struct TurntablePosition {
  double angle_deg = 0;  ///< From the home switch.
  int64_t steps = 0;     ///< The controller's count.
  bool homed = false;
};

class Turntable {
 public:
  virtual ~Turntable() = default;
  /// What it is, for logs and errors ("turntable on /dev/ttyACM0").
  virtual std::string name() const = 0;
  /// Homes (blocks): Ok at position 0, or DeviceError / Timeout saying why (the motor is off).
  virtual Status Home() = 0;
  /// Moves to `angle_deg` from home (blocks); the position reached.
  virtual StatusOr<TurntablePosition> MoveTo(double angle_deg) = 0;
  virtual StatusOr<TurntablePosition> Position() = 0;
};

/// The turntable the options describe, on `controller` for kind "controller" (which must outlive
/// it); writes the motion settings to the controller. InvalidInput for kind "none".
StatusOr<std::unique_ptr<Turntable>> OpenTurntable(const TurntableOptions& options, LightController* controller);

}  // namespace m23
