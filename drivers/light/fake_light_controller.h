// An in-process LightController for fast tests of the layers above: it keeps the state a real
// controller would (one channel lit at a time) and can be told to fail.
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

  /// The channel lit now (-1 for none), as a camera simulation would read it.
  int lit_channel() const;
  /// The channel armed for X-sync now (-1 for none).
  int armed_channel() const;
  /// Every call's name and argument, in order ("light 3", "off", "flash 20", ...).
  std::vector<std::string> calls() const;
  /// Makes the next `count` calls fail with `status` (e.g. Timeout, Disconnected).
  void FailNext(int count, Status status);

 private:
  Status Record(const std::string& call);

  LightControllerInfo info_;
  mutable std::mutex mutex_;
  int lit_ = -1, armed_ = -1;
  std::vector<std::string> calls_;
  int fail_count_ = 0;
  Status fail_status_;
};

}  // namespace m23
