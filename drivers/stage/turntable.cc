#include "drivers/stage/turntable.h"

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <thread>

#include "core/logging.h"
#include "drivers/light/fake_light_controller.h"

namespace m23 {

namespace {

using Clock = std::chrono::steady_clock;

// The firmware's ranges (firmware/protocol/protocol.h), kept here so that a profile is checked
// when it is read, before any controller answers.
constexpr int kMinSps = 10, kMaxSps = 5000, kMinAccel = 100, kMaxAccel = 100000;

// The controller's stepper, driven in degrees. Also the fake's: a FakeLightController behind it.
class ControllerTurntable final : public Turntable {
 public:
  ControllerTurntable(const TurntableOptions& options, LightController* controller,
                      std::unique_ptr<LightController> owned = nullptr)
      : options_(options), controller_(controller), owned_(std::move(owned)), log_(GetLogger("drivers")) {}

  std::string name() const override { return "turntable on " + controller_->info().port; }

  Status Configure() {
    M23_ASSIGN_OR_RETURN(motion_, options_.Motion());
    return controller_->ConfigureStage(motion_);
  }

  Status Home() override {
    M23_RETURN_IF_ERROR(controller_->StageHome().WithContext(name()));
    const auto deadline = Clock::now() + Seconds(options_.home_timeout_s + 1.0);
    M23_ASSIGN_OR_RETURN(const StageReport end, WaitAtRest(deadline, "homing"));
    if (!end.last_done() || !end.homed) {
      return DeviceError(fmt::format("{}: homing failed: {} (at step {}); the motor is off. Is the home switch "
                                     "connected, and home_timeout_s ({} s) long enough at home_speed_deg_s ({})?",
                                     name(), end.last_result_name, end.position_steps, options_.home_timeout_s,
                                     options_.home_speed_deg_s),
                         end.last_result);
    }
    log_->info("{}: homed", name());
    return Status::Ok();
  }

  StatusOr<TurntablePosition> MoveTo(double angle_deg) override {
    if (!std::isfinite(angle_deg)) return InvalidInput(name() + ": move to a non-finite angle");
    const int64_t target = options_.StepsOf(angle_deg);
    M23_ASSIGN_OR_RETURN(const StageReport start, controller_->GetStageStatus());
    M23_RETURN_IF_ERROR(controller_->StageMove(target).WithContext(name()));
    const double seconds = TrapezoidSeconds(std::abs(static_cast<double>(target - start.position_steps)));
    const auto deadline = Clock::now() + Seconds(seconds + options_.move_margin_s);
    M23_ASSIGN_OR_RETURN(const StageReport end, WaitAtRest(deadline, fmt::format("the move to {:.3f} deg", angle_deg)));
    if (!end.last_done() || end.position_steps != target) {
      return DeviceError(fmt::format("{}: the move to {:.3f} deg (step {}) ended at {:.3f} deg (step {}): {}; home "
                                     "it again before the next move",
                                     name(), angle_deg, target, options_.DegreesOf(end.position_steps),
                                     end.position_steps, end.last_result_name),
                         end.last_result);
    }
    return TurntablePosition{options_.DegreesOf(end.position_steps), end.position_steps, end.homed};
  }

  StatusOr<TurntablePosition> Position() override {
    M23_ASSIGN_OR_RETURN(const StageReport r, controller_->GetStageStatus());
    return TurntablePosition{options_.DegreesOf(r.position_steps), r.position_steps, r.homed};
  }

 private:
  static Clock::duration Seconds(double s) {
    return std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(s));
  }

  // The time of a trapezoidal move of `steps` under the configured speed and acceleration.
  double TrapezoidSeconds(double steps) const {
    const double v = motion_.max_speed_sps, a = motion_.accel_sps2;
    const double ramp_steps = v * v / a;  // accelerating and decelerating together
    if (steps <= ramp_steps) return 2 * std::sqrt(steps / a);
    return 2 * v / a + (steps - ramp_steps) / v;
  }

  // Polls until the stage is at rest; past the deadline stops it (all-off) and says so.
  StatusOr<StageReport> WaitAtRest(Clock::time_point deadline, const std::string& what) {
    for (;;) {
      StatusOr<StageReport> polled = controller_->GetStageStatus();
      if (!polled.ok()) {
        (void)controller_->AllOff();  // stops the motor if the line still carries it
        return Status(polled.status().code(),
                      fmt::format("{}: lost the controller during {}: {}; the controller stops the motor by itself "
                                  "once the host has been silent for its comms timeout (1 s by default)",
                                  name(), what, polled.status().message()));
      }
      const StageReport& r = *polled;
      if (r.at_rest()) return r;
      if (Clock::now() > deadline) {
        (void)controller_->AllOff();  // stops the motor
        return Timeout(fmt::format("{}: {} did not end in time (at step {}, target {}); stopped the motor", name(),
                                   what, r.position_steps, r.target_steps));
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(options_.poll_ms));
    }
  }

  TurntableOptions options_;
  LightController* controller_;
  std::unique_ptr<LightController> owned_;
  StageMotion motion_;
  std::shared_ptr<spdlog::logger> log_;
};

StatusOr<int> StepsPerSecond(double deg_s, int steps_per_rev, int lo, int hi, const char* field) {
  const double sps = deg_s * steps_per_rev / 360.0;
  if (!(sps >= lo && sps <= hi)) {
    return InvalidInput(
        fmt::format("stage.{}: {} is {:.0f} steps/s at {} steps per turn; the controller takes {} "
                    "to {}",
                    field, deg_s, sps, steps_per_rev, lo, hi));
  }
  return static_cast<int>(std::lround(sps));
}

}  // namespace

Status TurntableOptions::Check() const {
  M23_RETURN_IF_ERROR(CheckOptionFields(*this));
  if (kind != "none") M23_RETURN_IF_ERROR(Motion().status());
  return Status::Ok();
}

void TurntableOptions::ReadConfig(ConfigSection section) {
  ReadOptionFields(section, this);
}

StatusOr<StageMotion> TurntableOptions::Motion() const {
  StageMotion m;
  m.steps_per_rev = steps_per_rev;
  M23_ASSIGN_OR_RETURN(m.max_speed_sps,
                       StepsPerSecond(max_speed_deg_s, steps_per_rev, kMinSps, kMaxSps, "max_speed_deg_s"));
  M23_ASSIGN_OR_RETURN(m.accel_sps2, StepsPerSecond(accel_deg_s2, steps_per_rev, kMinAccel, kMaxAccel, "accel_deg_s2"));
  M23_ASSIGN_OR_RETURN(m.home_speed_sps,
                       StepsPerSecond(home_speed_deg_s, steps_per_rev, kMinSps, kMaxSps, "home_speed_deg_s"));
  m.home_timeout_ms = static_cast<int>(std::lround(home_timeout_s * 1000));
  return m;
}

int64_t TurntableOptions::StepsOf(double angle_deg) const {
  return std::llround(angle_deg * steps_per_rev / 360.0);
}

double TurntableOptions::DegreesOf(int64_t steps) const {
  return static_cast<double>(steps) * 360.0 / steps_per_rev;
}

std::vector<double> TurntableOptions::ViewAngles(int views) const {
  std::vector<double> angles;
  for (int v = 0; v < views; ++v) angles.push_back(DegreesOf(StepsOf(360.0 * v / views)));
  return angles;
}

StatusOr<std::unique_ptr<Turntable>> OpenTurntable(const TurntableOptions& options, LightController* controller) {
  M23_RETURN_IF_ERROR(options.Check().InTable("stage"));
  std::unique_ptr<ControllerTurntable> table;
  if (options.kind == "fake") {
    auto fake = std::make_unique<FakeLightController>(1);
    LightController* raw = fake.get();
    table = std::make_unique<ControllerTurntable>(options, raw, std::move(fake));
  } else if (options.kind == "controller") {
    if (!controller) return InvalidInput("stage.kind: \"controller\" needs the light controller ([lights.controller])");
    if (!controller->info().has_stage) {
      return InvalidInput("stage.kind: \"controller\", but the controller on " + controller->info().port +
                          " (firmware " + controller->info().firmware_version + ") has no turntable channel");
    }
    table = std::make_unique<ControllerTurntable>(options, controller);
  } else {
    return InvalidInput("stage.kind: \"none\": an operator turns the object, there is no turntable to open");
  }
  M23_RETURN_IF_ERROR(table->Configure().WithContext(table->name()));
  return std::unique_ptr<Turntable>(std::move(table));
}

}  // namespace m23
