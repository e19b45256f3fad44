// A rig of fakes for the sequencer's tests: a FakeLightController and a FakeCamera whose frames
// show the light that is lit (or armed) at the moment of the exposure, as the virtual rig's do:
// dark when none is, so a sequencer that forgets to light an LED gets a black frame.
#pragma once

#include <atomic>
#include <map>
#include <memory>
#include <set>
#include <string>

#include "capture/session/sequencer.h"
#include "drivers/camera/fake_camera.h"
#include "drivers/light/fake_light_controller.h"

namespace m23::testing {

/// What the fake scene does. Every field has a default.
struct FakeRigOptions {
  int channels = 8;                   ///< Channels of the fake controller.
  int width_px = 32, height_px = 24;  ///< Frame size.
  int ambient_level = 12;             ///< 8-bit level of a frame with no light.
  int lit_level = 120;                ///< 8-bit level added by a lit channel (plus the channel number).
  std::set<int> dead_channels;        ///< LEDs that never light: their frames look like the ambient.
  std::set<int> dead_shots;           ///< 1-based shots taken dark whatever is lit.
  std::set<int> saturating_channels;  ///< Channels whose frames are white (clipped).
  int capture_delay_ms = 0;           ///< Time each exposure takes.
  /// Shot numbers (1-based) whose capture fails with the given status (e.g. Disconnected).
  std::map<int, Status> failing_shots;
  /// At these shots (1-based), during the exposure, the controller's next `first` calls start
  /// failing with `second` (a serial line dropping mid-session).
  std::map<int, std::pair<int, Status>> light_faults_at_shot;
  /// Frames carry EXIF with their exposure time: the camera's shutter setting at the exposure.
  bool exif_exposure = false;
  /// With exif_exposure: the exposure time every frame's EXIF gives instead, e.g. "1/30" (a
  /// camera that ignores the shutter setting); empty: the setting's.
  std::string exif_fixed_shutter;
  int stop_at_shot = 0;  ///< Set `stop` when this shot is taken (0: never).
  std::atomic<bool>* stop = nullptr;
};

/// The fakes, wired together.
class FakeRig {
 public:
  explicit FakeRig(FakeRigOptions options = {});

  FakeCamera& camera() { return *camera_; }
  FakeLightController& lights() { return lights_; }
  /// Channels lit (or armed) at each exposure, in order (-1: none).
  const std::vector<int>& lit_at_shot() const { return lit_at_shot_; }
  /// The camera's shutter setting at each exposure, in order.
  const std::vector<std::string>& shutter_at_shot() const { return shutter_at_shot_; }

 private:
  StatusOr<std::string> Render(int shot, const std::string& name);

  FakeRigOptions options_;
  FakeLightController lights_;
  std::unique_ptr<FakeCamera> camera_;
  std::vector<int> lit_at_shot_;
  std::vector<std::string> shutter_at_shot_;
};

/// A plan for the fake rig: `views` views, lights 0..lights-1 (LEDs), JPEG frames, fast retries.
CapturePlan FakeRigPlan(int views, int lights);

/// A stage that records the views it was asked for.
class RecordingStage final : public Stage {
 public:
  Status MoveToView(int view, const std::string&) override {
    views.push_back(view);
    return Status::Ok();
  }
  std::vector<int> views;
};

}  // namespace m23::testing
