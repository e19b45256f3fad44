#include "drivers/light/fake_light_controller.h"

namespace m23 {

FakeLightController::FakeLightController(int channels) {
  info_.port = "fake";
  info_.protocol_version = 1;
  info_.firmware_version = "fake";
  info_.channel_count = channels;
  info_.has_flash = info_.has_shutter = info_.has_xsync = true;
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
