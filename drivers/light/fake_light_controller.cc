#include "drivers/light/fake_light_controller.h"

#include "firmware/protocol/protocol.h"

namespace m23 {

FakeLightController::FakeLightController(int channels) {
  info_.port = "fake";
  info_.protocol_version = 1;
  info_.firmware_version = "fake";
  info_.channel_count = channels;
  info_.has_flash = info_.has_shutter = info_.has_xsync = info_.has_stage = true;
  stage_.last_result_name = "none";
}

Status FakeLightController::Record(const std::string& call) {
  calls_.push_back(call);
  if (fail_count_ > 0) {
    --fail_count_;
    return fail_status_;
  }
  return Status::Ok();
}

Status FakeLightController::Light(int channel) {
  std::lock_guard lock(mutex_);
  M23_RETURN_IF_ERROR(Record("light " + std::to_string(channel)));
  if (stage_.moving || stage_.homing) return DeviceError("fake: light: the turntable is moving", 14);
  if (channel < 0 || channel >= info_.channel_count) {
    return InvalidInput("channel " + std::to_string(channel) + ": the fake controller has channels 0 to " +
                        std::to_string(info_.channel_count - 1));
  }
  lit_ = channel;
  armed_ = -1;
  return Status::Ok();
}

Status FakeLightController::AllOff() {
  std::lock_guard lock(mutex_);
  M23_RETURN_IF_ERROR(Record("off"));
  lit_ = armed_ = -1;
  return Status::Ok();
}

Status FakeLightController::Arm(int channel) {
  std::lock_guard lock(mutex_);
  M23_RETURN_IF_ERROR(Record("arm " + std::to_string(channel)));
  if (channel < 0 || channel >= info_.channel_count) return InvalidInput("channel out of range");
  lit_ = -1;
  armed_ = channel;
  return Status::Ok();
}

Status FakeLightController::Flash(int duration_ms) {
  std::lock_guard lock(mutex_);
  return Record("flash " + std::to_string(duration_ms));
}

Status FakeLightController::Shutter(int duration_ms) {
  std::lock_guard lock(mutex_);
  return Record("shutter " + std::to_string(duration_ms));
}

StatusOr<LightStatus> FakeLightController::GetStatus() {
  std::lock_guard lock(mutex_);
  M23_RETURN_IF_ERROR(Record("status"));
  LightStatus status;
  status.lit_channel = lit_;
  status.armed_channel = armed_;
  return status;
}

Status FakeLightController::StageHome() {
  std::lock_guard lock(mutex_);
  M23_RETURN_IF_ERROR(Record("stage home"));
  if (lit_ >= 0 || armed_ >= 0) return DeviceError("fake: home the turntable: a LED is lit or armed", 14);
  stage_.homing = true;
  stage_.target_steps = 0;
  return Status::Ok();
}

Status FakeLightController::StageMove(int64_t target_steps) {
  std::lock_guard lock(mutex_);
  M23_RETURN_IF_ERROR(Record("stage move " + std::to_string(target_steps)));
  if (lit_ >= 0 || armed_ >= 0) return DeviceError("fake: move the turntable: a LED is lit or armed", 14);
  if (!stage_.homed) return DeviceError("fake: move the turntable: not homed", 15);
  stage_.moving = true;
  stage_.target_steps = target_steps;
  return Status::Ok();
}

StatusOr<StageReport> FakeLightController::GetStageStatus() {
  std::lock_guard lock(mutex_);
  M23_RETURN_IF_ERROR(Record("stage status"));
  if (stage_.moving || stage_.homing) {  // the motion ends now
    stage_.enabled = true;
    if (fail_motion_result_ != 0) {
      stage_.position_steps = stage_.target_steps - fail_motion_short_;
      stage_.last_result = fail_motion_result_;
      stage_.homed = stage_.enabled = false;
      fail_motion_result_ = 0;
    } else {
      stage_.position_steps = stage_.target_steps;
      stage_.last_result = 1;
      if (stage_.homing) stage_.homed = true;
    }
    stage_.moving = stage_.homing = false;
    stage_.last_result_name = proto_stage_result_name(static_cast<uint8_t>(stage_.last_result));
  }
  stage_.home_switch = stage_.homed && stage_.position_steps == 0;
  return stage_;
}

Status FakeLightController::ConfigureStage(const StageMotion& m) {
  std::lock_guard lock(mutex_);
  return Record("stage configure " + std::to_string(m.steps_per_rev));
}

void FakeLightController::FailNextMotion(int result, int64_t steps_short) {
  std::lock_guard lock(mutex_);
  fail_motion_result_ = result;
  fail_motion_short_ = steps_short;
}

int64_t FakeLightController::stage_position() const {
  std::lock_guard lock(mutex_);
  return stage_.position_steps;
}

int FakeLightController::lit_channel() const {
  std::lock_guard lock(mutex_);
  return lit_;
}

int FakeLightController::armed_channel() const {
  std::lock_guard lock(mutex_);
  return armed_;
}

std::vector<std::string> FakeLightController::calls() const {
  std::lock_guard lock(mutex_);
  return calls_;
}

void FakeLightController::FailNext(int count, Status status) {
  std::lock_guard lock(mutex_);
  fail_count_ = count;
  fail_status_ = std::move(status);
}

}  // namespace m23
