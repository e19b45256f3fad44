// An in-process LightController for fast tests of the layers above: it keeps the state a real
// controller would (one channel lit at a time; a turntable that reaches its target at the next
// status, refuses to move while a LED is lit or armed and before homing) and can be told to fail.
#pragma once

#include <functional>
#include <mutex>
#include <vector>

#include "drivers/light/light_controller.h"

namespace m23 {

class FakeLightController final : public LightController {
 public:
  explicit FakeLightController(int channels);

  const LightControllerInfo& info() const override { return info_; }
  Status Light(int channel) override;
  Status AllOff() override;
  Status Arm(int channel) override;
  Status Flash(int duration_ms) override;
  Status Shutter(int duration_ms) override;
  StatusOr<LightStatus> GetStatus() override;
  Status StageHome() override;
  Status StageMove(int64_t target_steps) override;
  StatusOr<StageReport> GetStageStatus() override;
  Status ConfigureStage(const StageMotion& motion) override;

  /// The channel lit now (-1 for none), as a camera simulation would read it.
  int lit_channel() const;
  /// The channel armed for X-sync now (-1 for none).
  int armed_channel() const;
  /// Every call's name and argument, in order ("light 3", "off", "flash 20", ...).
  std::vector<std::string> calls() const;
  /// Makes the next `count` calls fail with `status` (e.g. Timeout, Disconnected).
  void FailNext(int count, Status status);
  /// The turntable's next motion ends with `result` (PROTO_STAGE_RESULT_*, e.g. 2 homing timed
  /// out, 4 comms loss) `steps_short` steps before its target, the motor off and home lost.
  void FailNextMotion(int result, int64_t steps_short = 0);
  int64_t stage_position() const;

 private:
  Status Record(const std::string& call);

  LightControllerInfo info_;
  mutable std::mutex mutex_;
  int lit_ = -1, armed_ = -1;
  StageReport stage_;
  int fail_motion_result_ = 0;
  int64_t fail_motion_short_ = 0;
  std::vector<std::string> calls_;
  int fail_count_ = 0;
  Status fail_status_;
};

}  // namespace m23
