// The capture sequencer: runs a CapturePlan on a camera and a light controller into a session on
// disk (session.h), crash-safe and resumable.
//
// Per view: Stage::MoveToView, an ambient frame with every light off, then for each light: light
// it (LED), arm it (X-sync flash) or ask the operator (hand-held); capture and download; check the
// frame (checksum, it decodes, brighter than the ambient, not saturated); light off; journal; next.
// With a highlight shutter, each view ends with every light (and the ambient) again at that
// shutter: the highlight frames light calibration reads the mirror spheres from.
// Transient device faults (kBusy, kTimeout) and failed frame checks are retried; anything else
// stops the session with a message naming the view, the light and the device. Every exit path
// turns the lights off (an RAII guard). A stop request (SIGINT/SIGTERM through
// InstallStopSignals) is honoured between exposures and marks the session "interrupted".
// Running the sequencer on a folder that already holds the session resumes it: the frames its
// journal records are skipped.
#pragma once

#include <atomic>
#include <csignal>
#include <filesystem>
#include <iosfwd>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "capture/session/session.h"
#include "core/options.h"
#include "core/status.h"
#include "drivers/camera/camera.h"
#include "drivers/light/light_controller.h"
#include "image/decode.h"

namespace m23 {

/// What to capture and how to check it. Every field has a default; Check() names a bad field.
/// How a captured frame is checked (on the decoded frame, linear 0..65535) and retaken when it
/// fails: the one definition, read from a rig profile's `[capture]` table (its keys are the
/// fields' names; `[capture.decode]` for `decode`) and used by the sequencer.
struct FrameCheckOptions {
  double check_percentile = 99;  ///< The "high level" of a frame: this percentile of its pixels, (0, 100].
  /// A lit frame's high level must exceed min_lit_over_ambient * the ambient's plus
  /// min_lit_increase, else it is black ("did LED N light?"). Factor (>= 1); 1 with 0 disables.
  double min_lit_over_ambient = 1.5;
  double min_lit_increase = 256;         ///< Counts of 65535 (>= 0), see min_lit_over_ambient.
  double max_saturated_fraction = 0.02;  ///< Largest fraction of saturated pixels, [0, 1]; 1 disables.
  int frame_retries = 2;                 ///< Exposures retaken after a failed frame check (>= 0).
  DecodeOptions decode;                  ///< How frames are decoded for the check.

  Status Check() const;
  template <typename Self, typename Visit>
  static void Fields(Self& self, Visit&& visit) {
    visit("check_percentile", self.check_percentile,
          Opt().Above(0).AtMost(100).Help("a frame's high level: this percentile"));
    visit("min_lit_over_ambient", self.min_lit_over_ambient,
          Opt().AtLeast(1).Help("a lit frame's high level over the ambient's, at least (1 with 0 disables)"));
    visit("min_lit_increase", self.min_lit_increase, Opt().AtLeast(0).Help("... plus this many counts of 65535"));
    visit("max_saturated_fraction", self.max_saturated_fraction,
          Opt().In(0, 1).Help("largest fraction of saturated pixels (1 disables)"));
    visit("frame_retries", self.frame_retries, Opt().AtLeast(0).Help("exposures retaken after a failed check"));
    visit("decode", self.decode, Opt().Runtime());  // `[capture.decode]`: ReadDecodeOptions
  }
};

struct CapturePlan {
  std::vector<std::string> views = {"view0"};  ///< View names in capture order (>= 1, unique).
  /// Each view's nominal pose (ViewInfo::nominal_cam_from_world), recorded in the session; empty
  /// when the rig does not know them, else one per view.
  std::vector<Rigid3d> nominal_poses;
  bool views_tied = false;  ///< ViewInfo::tied: the nominal poses come from one fixed rig.
  /// Each view's turntable angle (ViewInfo::stage_angle_deg), degrees; empty when an operator
  /// turns the object. The stage must report reaching it (Stage::angle_deg), else the run stops.
  std::vector<double> view_angles_deg;
  std::vector<LightInfo> lights;  ///< Lights in capture order (>= 1); an empty name: "l" + the channel.
  /// Camera settings by logical (or widget) name, applied with Camera::SetSetting before the
  /// first frame of every run, in name order.
  std::map<std::string, std::string> camera_settings;
  bool ambient_frame = true;  ///< Take a frame with every light off first in each view.

  FrameCheckOptions frame_check;  ///< How each frame is checked, and retaken when it fails.

  // Retries of devices.
  int device_retries = 3;      ///< Retries of a camera or light call that is Busy or timed out (>= 0).
  int retry_backoff_ms = 200;  ///< Wait before a device retry, doubled each time, ms (>= 0).

  /// The shutter of each light's highlight frame, e.g. "1/8000" (empty: none). After a view's lit
  /// frames the sequencer sets it, takes every light again (and the ambient frame, when the plan
  /// has one) as highlight frames, and sets camera_settings' "shutter" back. Only for LEDs, and
  /// it must be shorter than that "shutter" (CheckHighlightShutter).
  std::string highlight_shutter;

  /// Hand-held lights: wait this long before each exposure instead of prompting the operator
  /// (used when no Operator is given), ms (>= 0; 0: an Operator is required).
  int handheld_interval_ms = 0;
  /// Hand-held lights: the controller channel the flash's sync cord hangs on, armed before each
  /// exposure (the camera's X-sync contact fires it) and turned off after; -1: none.
  int handheld_trigger_channel = -1;

  /// Frames a whole session of this plan holds: per view, each light and the ambient frame, and
  /// each of those again as a highlight frame when there is a highlight shutter.
  int FrameCount() const;

  Status Check() const;
};

/// Whether highlight frames at `highlight_shutter` can be taken with these settings and lights
/// of this kind:
/// a shutter speed (ParseShutterSpeed), shorter than camera_settings' "shutter" (which must be
/// there: the lit frames' exposure, set again after the highlight frames), and LEDs only (a flash's
/// pulse is not shortened by the shutter; a hand-held light moves between exposures). The error
/// names no field: the caller prefixes its own (plan.highlight_shutter, capture.highlight_shutter).
Status CheckHighlightShutter(const std::string& highlight_shutter,
                             const std::map<std::string, std::string>& camera_settings, LightKind lights);

/// Moves the object (or asks for it to be moved) to a view.
class Stage {
 public:
  virtual ~Stage() = default;
  /// Returns when the object is at `view` (index) named `name`; Cancelled when the operator or a
  /// stop request ends the session.
  virtual Status MoveToView(int view, const std::string& name) = 0;
  /// Where a turntable stands after the last MoveToView, degrees from its home, recorded as the
  /// view's stage angle; nullopt for a stage that does not know (an operator).
  virtual std::optional<double> angle_deg() const { return std::nullopt; }
};

/// A stage that does nothing (a single view, or a rig where the object does not move).
class FixedStage final : public Stage {
 public:
  Status MoveToView(int, const std::string&) override { return Status::Ok(); }
};

/// A manual stage: prints "turn the object to view 2 (left) and press Enter" to `out` and waits
/// for a line on `in` (end of input: Cancelled). The first view is not prompted when
/// `prompt_first` is false (the object is already placed).
class PromptStage final : public Stage {
 public:
  PromptStage(std::istream& in, std::ostream& out, bool prompt_first = false)
      : in_(in), out_(out), prompt_first_(prompt_first) {}
  Status MoveToView(int view, const std::string& name) override;

 private:
  std::istream& in_;
  std::ostream& out_;
  bool prompt_first_;
  bool first_ = true;
};

/// The person holding a hand-held light.
class Operator {
 public:
  virtual ~Operator() = default;
  /// Returns when the operator has placed `light` for the next exposure of view `view`;
  /// Cancelled when they end the session.
  virtual Status ReadyForLight(int view, const LightInfo& light) = 0;
};

/// Prompts "place the flash at position 3 (l03) and press Enter" on `out`, reads a line of `in`.
class PromptOperator final : public Operator {
 public:
  PromptOperator(std::istream& in, std::ostream& out) : in_(in), out_(out) {}
  Status ReadyForLight(int view, const LightInfo& light) override;

 private:
  std::istream& in_;
  std::ostream& out_;
};

/// Waits `interval_ms` between hand-held exposures (the operator moves the light meanwhile);
/// returns early with Cancelled when `stop` is set.
class IntervalOperator final : public Operator {
 public:
  IntervalOperator(int interval_ms, const std::atomic<bool>* stop) : interval_ms_(interval_ms), stop_(stop) {}
  Status ReadyForLight(int view, const LightInfo& light) override;

 private:
  int interval_ms_;
  const std::atomic<bool>* stop_;
};

/// Makes SIGINT and SIGTERM set `*stop` (the handler only stores to the atomic, which is
/// async-signal-safe) for as long as the guard lives; the previous handlers come back after.
/// One guard at a time per process. Handlers use SA_RESTART: blocking calls in the drivers are
/// not cut short; the sequencer reads the flag between exposures and between retries.
class StopSignals {
 public:
  explicit StopSignals(std::atomic<bool>* stop);
  ~StopSignals();
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;

 private:
  struct sigaction old_int_ {
  }, old_term_{};
};

/// Installs StopSignals for `stop`; keep the returned guard alive during the capture.
std::unique_ptr<StopSignals> InstallStopSignals(std::atomic<bool>* stop);

/// The devices and people the sequencer works with. Only `camera` is required.
struct SequencerDevices {
  Camera* camera = nullptr;
  LightController* lights = nullptr;        ///< Required when the plan has led or flash lights.
  Stage* stage = nullptr;                   ///< null: FixedStage (then only one view is allowed).
  Operator* person = nullptr;               ///< For hand-held lights; null: IntervalOperator.
  const std::atomic<bool>* stop = nullptr;  ///< Set to stop between exposures (may be null).
};

/// Where the session goes and what to record about the rig when it is new.
struct SessionTarget {
  std::filesystem::path dir;  ///< The session folder; resumed when it holds a session.
  std::string rig_name;       ///< Recorded in a new session's manifest.
  std::string rig_toml;       ///< The rig config's text, copied to rig.toml of a new session.
};

/// Mean time of each step of a frame, ms.
struct FrameTimings {
  double light_ms = 0;     ///< Light / arm / operator (and the LED off after the exposure).
  double capture_ms = 0;   ///< The camera's capture call (exposure, events).
  double download_ms = 0;  ///< The camera's download and verification.
  double check_ms = 0;     ///< Hash, decode and frame statistics.
  double store_ms = 0;     ///< Rename into place, folder sync and journal append.
  double total_ms = 0;     ///< The whole frame, retries included.
};

/// How a capture run ended.
enum class CaptureOutcome { kComplete, kInterrupted, kFailed };
/// "complete", "interrupted", "failed".
const char* CaptureOutcomeName(CaptureOutcome outcome);

/// What RunSequencer did.
struct CaptureSessionResult {
  CaptureOutcome outcome = CaptureOutcome::kFailed;
  Status status;        ///< Ok when complete; the error (or Cancelled) otherwise.
  std::string message;  ///< For the operator: what happened and, on failure, what to check.
  std::filesystem::path session_dir;
  int frames_total = 0;       ///< Frames the plan has.
  int frames_captured = 0;    ///< Frames recorded by this run.
  int frames_skipped = 0;     ///< Frames already recorded (resume).
  int device_retries = 0;     ///< Camera or light calls retried (Busy, Timeout).
  int frame_retries = 0;      ///< Exposures retaken after a failed frame check.
  FrameTimings mean_timings;  ///< Mean per frame recorded by this run.
  double total_s = 0;         ///< Wall time of the run.

  /// Whether the session is complete and can be processed.
  bool usable() const { return outcome == CaptureOutcome::kComplete; }
  /// One paragraph: outcome, frames, retries, timings.
  std::string BriefReport() const;
};

/// The session header a new session of `plan` gets on `camera` (views, lights, settings).
SessionHeader MakeSessionHeader(const CapturePlan& plan, const Camera& camera, const std::string& rig_name);

/// Runs `plan` into `target.dir`, creating the session or resuming it (the plan's views and
/// lights must then match the session's). Never throws; the outcome says what happened and the
/// session's status on disk says the same.
CaptureSessionResult RunSequencer(const CapturePlan& plan, const SequencerDevices& devices,
                                  const SessionTarget& target);

}  // namespace m23
