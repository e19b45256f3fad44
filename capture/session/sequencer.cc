#include "capture/session/sequencer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <istream>
#include <optional>
#include <ostream>
#include <set>
#include <thread>

#include "core/file_util.h"
#include "core/hash.h"
#include "core/logging.h"
#include "core/progress.h"
#include "core/time.h"
#include "drivers/camera/file_check.h"

namespace m23 {
namespace fs = std::filesystem;

namespace {

using Clock = std::chrono::steady_clock;

double MsSince(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

bool StopRequested(const std::atomic<bool>* stop) {
  return stop != nullptr && stop->load();
}

bool IsTransient(const Status& status) {
  return status.code() == StatusCode::kBusy || status.code() == StatusCode::kTimeout;
}

std::string LightName(const LightInfo& light) {
  if (!light.name.empty()) return light.name;
  char name[16];
  std::snprintf(name, sizeof name, "l%02d", light.channel);
  return name;
}

/// The brightness statistics the frame check uses.
struct FrameStats {
  double mean = 0;                ///< Mean over pixels of the channel mean.
  double high = 0;                ///< The plan's percentile of the channel mean.
  double saturated_fraction = 0;  ///< Pixels with any channel at the saturation level.
};

FrameStats MeasureFrame(const cv::Mat& image, int saturation_level, double percentile) {
  M23_CHECK(image.depth() == CV_16U) << "DecodeImage returns 16-bit images";
  const int channels = image.channels();
  std::vector<uint64_t> histogram(65536, 0);
  uint64_t saturated = 0;
  double sum = 0;
  for (int y = 0; y < image.rows; ++y) {
    const uint16_t* row = image.ptr<uint16_t>(y);
    for (int x = 0; x < image.cols; ++x) {
      uint32_t total = 0;
      uint16_t brightest = 0;
      for (int c = 0; c < channels; ++c) {
        const uint16_t v = row[x * channels + c];
        total += v;
        brightest = std::max(brightest, v);
      }
      const uint32_t level = total / static_cast<uint32_t>(channels);
      ++histogram[level];
      sum += level;
      if (brightest >= saturation_level) ++saturated;
    }
  }
  const uint64_t pixels = static_cast<uint64_t>(image.rows) * static_cast<uint64_t>(image.cols);
  FrameStats stats;
  if (pixels == 0) return stats;
  stats.mean = sum / static_cast<double>(pixels);
  stats.saturated_fraction = static_cast<double>(saturated) / static_cast<double>(pixels);
  const uint64_t rank = static_cast<uint64_t>(std::ceil(percentile / 100.0 * static_cast<double>(pixels)));
  uint64_t seen = 0;
  for (int level = 0; level < 65536; ++level) {
    seen += histogram[level];
    if (seen >= std::max<uint64_t>(rank, 1)) {
      stats.high = level;
      break;
    }
  }
  return stats;
}

std::atomic<std::atomic<bool>*> g_stop_flag{nullptr};

extern "C" void HandleStopSignal(int) {
  std::atomic<bool>* flag = g_stop_flag.load();
  if (flag != nullptr) flag->store(true);
}

}  // namespace

// ---- Plan -------------------------------------------------------------------------------------

Status FrameCheckOptions::Check() const {
  M23_RETURN_IF_ERROR(CheckOptionFields(*this));
  return decode.Check().WithContext("decode");
}

Status CapturePlan::Check() const {
  if (views.empty()) return InvalidInput("plan.views: at least one view is needed");
  if (!view_angles_deg.empty() && view_angles_deg.size() != views.size()) {
    return InvalidInput("plan.view_angles_deg: " + std::to_string(view_angles_deg.size()) + " angles for " +
                        std::to_string(views.size()) + " views");
  }
  if (!nominal_poses.empty() && nominal_poses.size() != views.size()) {
    return InvalidInput("plan.nominal_poses: " + std::to_string(nominal_poses.size()) + " poses for " +
                        std::to_string(views.size()) + " views (give one per view, or none)");
  }
  std::set<std::string> view_names;
  for (size_t i = 0; i < views.size(); ++i) {
    if (views[i].empty()) return InvalidInput("plan.views[" + std::to_string(i) + "]: empty name");
    if (!view_names.insert(views[i]).second) {
      return InvalidInput("plan.views[" + std::to_string(i) + "]: duplicate name '" + views[i] + "'");
    }
  }
  if (lights.empty()) return InvalidInput("plan.lights: at least one light is needed");
  std::set<int> channels;
  std::set<std::string> light_names;
  for (size_t i = 0; i < lights.size(); ++i) {
    const std::string field = "plan.lights[" + std::to_string(i) + "]";
    if (lights[i].channel < 0) {
      return InvalidInput(field + ".channel: must be >= 0, got " + std::to_string(lights[i].channel));
    }
    if (!channels.insert(lights[i].channel).second) {
      return InvalidInput(field + ".channel: duplicate channel " + std::to_string(lights[i].channel));
    }
    if (!light_names.insert(LightName(lights[i])).second) {
      return InvalidInput(field + ".name: duplicate name '" + LightName(lights[i]) + "'");
    }
    if (lights[i].nominal_direction) {
      const double norm = lights[i].nominal_direction->norm();
      if (std::abs(norm - 1) > 1e-3) {
        return InvalidInput(field + ".nominal_direction: must be a unit vector, its norm is " + std::to_string(norm));
      }
    }
    if (lights[i].nominal_position && !lights[i].nominal_position->allFinite()) {
      return InvalidInput(field + ".nominal_position: must be finite");
    }
  }
  for (const auto& [name, value] : camera_settings) {
    if (name.empty()) return InvalidInput("plan.camera_settings: empty setting name");
  }
  M23_RETURN_IF_ERROR(frame_check.Check().WithContext("plan"));
  if (device_retries < 0) {
    return InvalidInput("plan.device_retries: must be >= 0, got " + std::to_string(device_retries));
  }
  if (retry_backoff_ms < 0) {
    return InvalidInput("plan.retry_backoff_ms: must be >= 0, got " + std::to_string(retry_backoff_ms));
  }
  if (handheld_interval_ms < 0) {
    return InvalidInput("plan.handheld_interval_ms: must be >= 0, got " + std::to_string(handheld_interval_ms));
  }
  if (!highlight_shutter.empty()) {
    for (const LightInfo& light : lights) {
      M23_RETURN_IF_ERROR(
          CheckHighlightShutter(highlight_shutter, camera_settings, light.kind).WithContext("plan.highlight_shutter"));
    }
  }
  return Status::Ok();
}

int CapturePlan::FrameCount() const {
  const int per_view = static_cast<int>(lights.size()) + (ambient_frame ? 1 : 0);
  return static_cast<int>(views.size()) * per_view * (highlight_shutter.empty() ? 1 : 2);
}

Status CheckHighlightShutter(const std::string& highlight_shutter,
                             const std::map<std::string, std::string>& camera_settings, LightKind lights) {
  if (lights != LightKind::kLed) {
    return InvalidInput(std::string("highlight frames need LEDs (a flash's pulse is not shortened by the shutter, and "
                                    "a hand-held light moves between exposures), not ") +
                        LightKindName(lights) + " lights");
  }
  M23_ASSIGN_OR_RETURN(const double highlight_s, ParseShutterSpeed(highlight_shutter));
  const auto shutter = camera_settings.find("shutter");
  if (shutter == camera_settings.end()) {
    return InvalidInput("'" + highlight_shutter +
                        "' needs the lit frames' shutter in the camera settings (shutter = ...), to set it back "
                        "after the highlight frames");
  }
  const StatusOr<double> lit_s = ParseShutterSpeed(shutter->second);
  if (!lit_s.ok()) {
    return InvalidInput(
        "the lit frames' shutter (the camera settings' shutter) must be a shutter speed to compare "
        "with: " +
        lit_s.status().message());
  }
  if (!(highlight_s < *lit_s)) {
    return InvalidInput("'" + highlight_shutter + "' must be shorter than the lit frames' shutter '" + shutter->second +
                        "'");
  }
  return Status::Ok();
}

// ---- Stage, operator, signals -----------------------------------------------------------------

Status PromptStage::MoveToView(int view, const std::string& name) {
  const bool first = first_;
  first_ = false;
  if (first && !prompt_first_) return Status::Ok();
  out_ << "Turn the object to view " << view << " (" << name << ") and press Enter." << std::endl;
  std::string line;
  if (!std::getline(in_, line)) return Cancelled("the operator ended the session (no answer for view " + name + ")");
  return Status::Ok();
}

Status PromptOperator::ReadyForLight(int view, const LightInfo& light) {
  out_ << "View " << view << ": place the light at position " << light.channel << " (" << light.name
       << ") and press Enter." << std::endl;
  std::string line;
  if (!std::getline(in_, line)) return Cancelled("the operator ended the session (at light " + light.name + ")");
  return Status::Ok();
}

Status IntervalOperator::ReadyForLight(int, const LightInfo& light) {
  const auto end = Clock::now() + std::chrono::milliseconds(interval_ms_);
  while (Clock::now() < end) {
    if (StopRequested(stop_)) return Cancelled("stopped while waiting for light " + light.name);
    std::this_thread::sleep_for(std::min<Clock::duration>(std::chrono::milliseconds(20), end - Clock::now()));
  }
  return Status::Ok();
}

StopSignals::StopSignals(std::atomic<bool>* stop) {
  M23_CHECK(stop != nullptr && stop->is_lock_free()) << "the stop flag must be a lock-free atomic";
  g_stop_flag.store(stop);
  struct sigaction action {};
  action.sa_handler = HandleStopSignal;
  sigemptyset(&action.sa_mask);
  // SA_RESTART: the drivers' blocking calls are not cut short; the flag is read between exposures.
  action.sa_flags = SA_RESTART;
  sigaction(SIGINT, &action, &old_int_);
  sigaction(SIGTERM, &action, &old_term_);
}

StopSignals::~StopSignals() {
  sigaction(SIGINT, &old_int_, nullptr);
  sigaction(SIGTERM, &old_term_, nullptr);
  g_stop_flag.store(nullptr);
}

std::unique_ptr<StopSignals> InstallStopSignals(std::atomic<bool>* stop) {
  return std::make_unique<StopSignals>(stop);
}

// ---- Result -----------------------------------------------------------------------------------

const char* CaptureOutcomeName(CaptureOutcome outcome) {
  switch (outcome) {
    case CaptureOutcome::kComplete: return "complete";
    case CaptureOutcome::kInterrupted: return "interrupted";
    case CaptureOutcome::kFailed: return "failed";
  }
  return "?";
}

std::string CaptureSessionResult::BriefReport() const {
  char text[512];
  std::snprintf(text, sizeof text,
                "capture %s: %d of %d frames (%d this run, %d already recorded), %d device retries, %d frames "
                "retaken, %.2f s; per frame: light %.1f ms, capture %.1f ms, download %.1f ms, check %.1f ms, "
                "store %.1f ms, total %.1f ms",
                CaptureOutcomeName(outcome), frames_captured + frames_skipped, frames_total, frames_captured,
                frames_skipped, device_retries, frame_retries, total_s, mean_timings.light_ms, mean_timings.capture_ms,
                mean_timings.download_ms, mean_timings.check_ms, mean_timings.store_ms, mean_timings.total_ms);
  std::string report = text;
  if (!message.empty()) report += "\n" + message;
  return report;
}

SessionHeader MakeSessionHeader(const CapturePlan& plan, const Camera& camera, const std::string& rig_name) {
  SessionHeader header;
  header.rig_name = rig_name;
  header.camera.model = camera.info().model;
  header.camera.port = camera.info().port;
  header.camera.settings = plan.camera_settings;
  header.camera.highlight_shutter = plan.highlight_shutter;
  for (size_t i = 0; i < plan.views.size(); ++i) {
    ViewInfo view{static_cast<int>(i), plan.views[i]};
    if (!plan.nominal_poses.empty()) view.nominal_cam_from_world = plan.nominal_poses[i];
    view.tied = plan.views_tied;
    if (!plan.view_angles_deg.empty()) view.stage_angle_deg = plan.view_angles_deg[i];
    header.views.push_back(view);
  }
  for (const LightInfo& light : plan.lights) {
    LightInfo recorded = light;
    recorded.name = LightName(light);
    header.lights.push_back(recorded);
  }
  return header;
}

// ---- The sequencer ----------------------------------------------------------------------------

namespace {

/// Turns the lights off when it goes out of scope, whatever the path out.
class LightsOffGuard {
 public:
  explicit LightsOffGuard(LightController* lights) : lights_(lights) {}
  ~LightsOffGuard() {
    if (lights_ == nullptr) return;
    for (int attempt = 0; attempt < 3; ++attempt) {
      const Status s = lights_->AllOff();
      if (s.ok()) return;
      GetLogger("capture")->warn("turning the lights off failed (attempt {}): {}", attempt + 1, s.ToString());
    }
    GetLogger("capture")->error("the lights may still be on: the controller did not answer AllOff; check the rig");
  }
  LightsOffGuard(const LightsOffGuard&) = delete;
  LightsOffGuard& operator=(const LightsOffGuard&) = delete;

 private:
  LightController* lights_;
};

/// A frame check that failed: the exposure is taken again.
struct CheckFailure {
  std::string reason;
};

class Sequencer {
 public:
  Sequencer(const CapturePlan& plan, const SequencerDevices& devices, CaptureSessionResult* result)
      : plan_(plan), devices_(devices), result_(result), log_(GetLogger("capture")) {}

  /// Runs the plan into `writer`'s session.
  Status Run(SessionWriter* writer);

 private:
  // Calls `call` (returning Status) again while it fails with Busy or Timeout, up to the plan's
  // device_retries; the error names `what`.
  // `stoppable` false: a stop request does not cut the retries short (setting the camera back).
  template <typename Call>
  Status WithRetries(const std::string& what, Call&& call, bool stoppable = true) {
    int backoff_ms = plan_.retry_backoff_ms;
    for (int attempt = 0;; ++attempt) {
      const Status s = call();
      if (s.ok()) return s;
      if (!IsTransient(s) || attempt >= plan_.device_retries) {
        if (IsTransient(s))
          return s.WithContext(what + " (still failing after " + std::to_string(attempt) + " retries)");
        return s.WithContext(what);
      }
      ++result_->device_retries;
      log_->warn("{}: {}; retrying in {} ms", what, s.ToString(), backoff_ms);
      std::this_thread::sleep_for(std::chrono::milliseconds(backoff_ms));
      // A stop request does not wait for a device that keeps failing.
      if (stoppable && StopRequested(devices_.stop)) return s.WithContext(what + " (stopped while retrying)");
      backoff_ms *= 2;
    }
  }

  // The frames of view `view` the plan has and the session does not record yet.
  int MissingFrames(int view) const;
  // Takes a view's highlight frames that are missing, at the plan's highlight shutter, and sets
  // the lit frames' shutter back (also when one fails).
  Status TakeHighlightFrames(const ViewInfo& view, Progress* progress);
  // `highlight`: a highlight frame (the plan's highlight shutter is set).
  Status TakeFrame(int view, const LightInfo* light, const FrameExposure* ambient, bool highlight = false);
  std::optional<CheckFailure> CheckFrame(const CaptureResult& capture, const LightInfo* light, bool highlight,
                                         const FrameExposure* ambient, FrameExposure* exposure);
  Status StoreFrame(int view, const LightInfo* light, bool highlight, const CaptureResult& capture,
                    const FrameExposure& exposure);
  std::string FrameName(int view, const LightInfo* light, bool highlight) const;

  const CapturePlan& plan_;
  SequencerDevices devices_;
  CaptureSessionResult* result_;
  std::shared_ptr<spdlog::logger> log_;
  SessionWriter* writer_ = nullptr;
  FrameTimings sums_;
  Clock::time_point frame_start_;
};

std::string Sequencer::FrameName(int view, const LightInfo* light, bool highlight) const {
  std::string name = "view " + std::to_string(view) + " (" + writer_->session().views()[view].name + "), ";
  const char* kind = highlight ? " highlight frame" : "";
  if (light == nullptr) return name + (highlight ? "ambient highlight frame" : "ambient frame");
  return name + "light " + std::to_string(light->channel) + " (" + light->name + ")" + kind;
}

Status Sequencer::Run(SessionWriter* writer) {
  writer_ = writer;
  const Session& session = writer->session();
  LightsOffGuard guard(devices_.lights);
  if (devices_.lights != nullptr) {
    M23_RETURN_IF_ERROR(WithRetries("light controller: all off", [&] { return devices_.lights->AllOff(); }));
  }
  for (const auto& setting : plan_.camera_settings) {
    const std::string &name = setting.first, &value = setting.second;  // (clang 14 cannot capture bindings)
    M23_RETURN_IF_ERROR(WithRetries("camera: setting " + name + " = " + value,
                                    [&] { return devices_.camera->SetSetting(name, value); }));
  }

  // What is left to take: the frames the journal does not record.
  int todo = 0;
  for (const ViewInfo& view : session.views()) todo += MissingFrames(view.index);
  result_->frames_total = plan_.FrameCount();
  result_->frames_skipped = result_->frames_total - todo;
  if (result_->frames_skipped > 0) {
    log_->info("resuming: {} of {} frames already recorded, {} to take", result_->frames_skipped, result_->frames_total,
               todo);
  }
  Progress progress("capture", todo);

  Stage* stage = devices_.stage;
  FixedStage fixed_stage;
  if (stage == nullptr) stage = &fixed_stage;
  for (const ViewInfo& view : session.views()) {
    if (MissingFrames(view.index) == 0) continue;
    const bool ambient_todo = plan_.ambient_frame && session.FindFrame(view.index, kAmbientLight) == nullptr;
    if (StopRequested(devices_.stop)) return Cancelled("stopped before view " + view.name);
    log_->info("view {} ({})", view.index, view.name);
    M23_RETURN_IF_ERROR(stage->MoveToView(view.index, view.name).WithContext("stage: view " + view.name));
    if (view.stage_angle_deg) {
      const std::optional<double> at = stage->angle_deg();
      if (!at || std::abs(*at - *view.stage_angle_deg) > 1e-6) {
        return DeviceError(fmt::format("stage: view {}: the session records the turntable at {:.4f} deg, the "
                                       "stage reports {}",
                                       view.name, *view.stage_angle_deg,
                                       at ? fmt::format("{:.4f} deg", *at) : std::string("no angle")),
                           0);
      }
    }

    if (ambient_todo) {
      M23_RETURN_IF_ERROR(TakeFrame(view.index, nullptr, nullptr));
      progress.Step();
    }
    const FrameRecord* ambient_frame = session.FindFrame(view.index, kAmbientLight);
    // Copied: appending frames may move the record.
    std::optional<FrameExposure> ambient;
    if (ambient_frame != nullptr) ambient = ambient_frame->exposure;
    for (const LightInfo& light : session.lights()) {
      if (session.FindFrame(view.index, light.channel) != nullptr) continue;
      M23_RETURN_IF_ERROR(TakeFrame(view.index, &light, ambient ? &*ambient : nullptr));
      progress.Step();
    }
    if (!plan_.highlight_shutter.empty()) M23_RETURN_IF_ERROR(TakeHighlightFrames(view, &progress));
    M23_RETURN_IF_ERROR(writer->WriteManifest());  // a milestone: the manifest catches up with the journal
  }
  progress.Finish();
  return Status::Ok();
}

int Sequencer::MissingFrames(int view) const {
  const Session& session = writer_->session();
  int missing = 0;
  for (const bool highlight : {false, true}) {
    if (highlight && plan_.highlight_shutter.empty()) continue;
    if (plan_.ambient_frame && session.FindFrame(view, kAmbientLight, highlight) == nullptr) ++missing;
    for (const LightInfo& light : session.lights())
      missing += session.FindFrame(view, light.channel, highlight) == nullptr;
  }
  return missing;
}

Status Sequencer::TakeHighlightFrames(const ViewInfo& view, Progress* progress) {
  const Session& session = writer_->session();
  std::vector<const LightInfo*> todo;  // null: the ambient highlight frame
  if (plan_.ambient_frame && session.FindFrame(view.index, kAmbientLight, true) == nullptr) todo.push_back(nullptr);
  for (const LightInfo& light : session.lights())
    if (session.FindFrame(view.index, light.channel, true) == nullptr) todo.push_back(&light);
  if (todo.empty()) return Status::Ok();
  if (StopRequested(devices_.stop)) return Cancelled("stopped before the highlight frames of view " + view.name);
  const std::string lit_shutter = plan_.camera_settings.at("shutter");  // CheckHighlightShutter: it is there
  Status taken =
      WithRetries("view " + view.name + ": camera: shutter = " + plan_.highlight_shutter + " (highlight frames)",
                  [&] { return devices_.camera->SetSetting("shutter", plan_.highlight_shutter); });
  for (const LightInfo* light : todo) {
    if (!taken.ok()) break;
    taken = TakeFrame(view.index, light, nullptr, /*highlight=*/true);
    if (taken.ok()) progress->Step();
  }
  // Set back whatever happened, a failed set included (the camera may have applied it before
  // failing), and a stop request does not cut it short: a failed or stopped run leaves the camera
  // as the profile says. (A crash does not; the next run sets every camera setting first.)
  const Status restored = WithRetries(
      "view " + view.name + ": camera: shutter = " + lit_shutter + " (after the highlight frames)",
      [&] { return devices_.camera->SetSetting("shutter", lit_shutter); }, /*stoppable=*/false);
  if (taken.ok()) return restored;
  if (!restored.ok()) {
    log_->error("{}; the camera may still be at {}", restored.ToString(), plan_.highlight_shutter);
    return Status(taken.code(), taken.message() + "; and then " + restored.message(), taken.device_code());
  }
  return taken;
}

Status Sequencer::TakeFrame(int view, const LightInfo* light, const FrameExposure* ambient, bool highlight) {
  const Clock::time_point frame_start = Clock::now();
  const std::string frame_name = FrameName(view, light, highlight);
  FrameTimings t;
  std::string last_failure;
  for (int attempt = 0; attempt <= plan_.frame_check.frame_retries; ++attempt) {
    if (StopRequested(devices_.stop)) return Cancelled("stopped before " + frame_name);
    if (attempt > 0) {
      ++result_->frame_retries;
      log_->warn("{}: {}; taking it again ({} of {})", frame_name, last_failure, attempt,
                 plan_.frame_check.frame_retries);
    }
    // Light (or arm, or ask the operator).
    Clock::time_point start = Clock::now();
    LightController* lights = devices_.lights;
    if (light == nullptr) {
      if (lights != nullptr) {
        M23_RETURN_IF_ERROR(WithRetries(frame_name + ": light controller: all off", [&] { return lights->AllOff(); }));
      }
    } else if (light->kind == LightKind::kLed) {
      M23_RETURN_IF_ERROR(WithRetries(frame_name + ": light controller: light " + std::to_string(light->channel),
                                      [&] { return lights->Light(light->channel); }));
    } else if (light->kind == LightKind::kFlash) {
      M23_RETURN_IF_ERROR(WithRetries(frame_name + ": light controller: arm " + std::to_string(light->channel),
                                      [&] { return lights->Arm(light->channel); }));
    } else {
      M23_RETURN_IF_ERROR(devices_.person->ReadyForLight(view, *light).WithContext(frame_name));
      if (StopRequested(devices_.stop)) return Cancelled("stopped before " + frame_name);
      if (const int trigger = plan_.handheld_trigger_channel; trigger >= 0) {
        M23_RETURN_IF_ERROR(WithRetries(frame_name + ": light controller: arm the flash on " + std::to_string(trigger),
                                        [&] { return lights->Arm(trigger); }));
      }
    }
    t.light_ms += MsSince(start);

    // Capture and download into frames/.incoming (emptied first: a retry must not pick up the
    // files of the attempt before).
    const fs::path incoming = writer_->IncomingDir();
    std::error_code ec;
    fs::remove_all(incoming, ec);
    M23_RETURN_IF_ERROR(EnsureDirectory(incoming));
    CaptureRequest request;
    request.out_dir = incoming;
    std::optional<CaptureResult> capture;
    start = Clock::now();
    const Status captured = WithRetries(frame_name + ": camera", [&]() -> Status {
      auto r = devices_.camera->Capture(request);
      if (!r.ok()) return r.status();
      capture = std::move(r).value();
      return Status::Ok();
    });
    const double camera_ms = MsSince(start);
    // The light goes off right after the exposure, whether it worked or not.
    start = Clock::now();
    if (light != nullptr && (light->kind != LightKind::kHandheld || plan_.handheld_trigger_channel >= 0)) {
      M23_RETURN_IF_ERROR(WithRetries(frame_name + ": light controller: all off", [&] { return lights->AllOff(); }));
    }
    t.light_ms += MsSince(start);
    // A download that stays corrupted (the driver has already fetched it again) is a frame to
    // take again, like one that fails its check: the exposure is repeatable, the file is not kept.
    if (!captured.ok() && captured.code() == StatusCode::kDeviceError && captured.device_code() == kCorruptedDataCode) {
      last_failure = captured.message();
      continue;
    }
    M23_RETURN_IF_ERROR(captured);
    if (capture->files.empty()) {
      return DeviceError(frame_name + ": camera: the exposure produced no file", 0);
    }
    // The camera's own split when it gives one (retries included in the capture part).
    t.download_ms += std::min(capture->download_ms, camera_ms);
    t.capture_ms += camera_ms - std::min(capture->download_ms, camera_ms);

    start = Clock::now();
    FrameExposure exposure;
    const std::optional<CheckFailure> failure = CheckFrame(*capture, light, highlight, ambient, &exposure);
    t.check_ms += MsSince(start);
    if (failure) {
      last_failure = failure->reason;
      for (const CapturedFile& file : capture->files) fs::remove(file.path, ec);
      continue;
    }

    start = Clock::now();
    M23_RETURN_IF_ERROR(StoreFrame(view, light, highlight, *capture, exposure));
    t.store_ms += MsSince(start);
    t.total_ms = MsSince(frame_start);
    log_->debug("{}: light {:.1f} ms, capture {:.1f} ms, download {:.1f} ms, check {:.1f} ms, store {:.1f} ms",
                frame_name, t.light_ms, t.capture_ms, t.download_ms, t.check_ms, t.store_ms);
    sums_.light_ms += t.light_ms;
    sums_.capture_ms += t.capture_ms;
    sums_.download_ms += t.download_ms;
    sums_.check_ms += t.check_ms;
    sums_.store_ms += t.store_ms;
    sums_.total_ms += t.total_ms;
    ++result_->frames_captured;
    const double n = result_->frames_captured;
    result_->mean_timings = {sums_.light_ms / n, sums_.capture_ms / n, sums_.download_ms / n,
                             sums_.check_ms / n, sums_.store_ms / n,   sums_.total_ms / n};
    return Status::Ok();
  }
  const int exposures = plan_.frame_check.frame_retries + 1;
  return Failed(frame_name + ": " + last_failure + " (" +
                (exposures == 1 ? std::string("the exposure was rejected; frame_retries is 0)")
                                : "all " + std::to_string(exposures) + " exposures rejected)"));
}

std::optional<CheckFailure> Sequencer::CheckFrame(const CaptureResult& capture, const LightInfo* light, bool highlight,
                                                  const FrameExposure* ambient, FrameExposure* exposure) {
  for (const CapturedFile& file : capture.files) {
    auto sha = Sha256OfFile(file.path);
    if (!sha.ok()) return CheckFailure{sha.status().message()};
    if (*sha != file.sha256) return CheckFailure{"checksum of " + file.camera_name + " changed after its download"};
  }
  // The first file (RAW when there are several) is the one the reconstruction uses.
  auto decoded = DecodeImage(capture.files.front().path, plan_.frame_check.decode);
  if (!decoded.ok()) return CheckFailure{"does not decode: " + decoded.status().message()};
  const FrameMetadata& meta = decoded->metadata;
  const FrameStats stats = MeasureFrame(decoded->image, meta.saturation_level, plan_.frame_check.check_percentile);
  exposure->exposure_s = meta.exposure_s;
  exposure->iso = meta.iso;
  exposure->aperture_f = meta.aperture_f;
  exposure->focal_length_mm = meta.focal_length_mm;
  exposure->mean_level = stats.mean;
  exposure->high_level = stats.high;
  exposure->saturated_fraction = stats.saturated_fraction;
  if (stats.saturated_fraction > plan_.frame_check.max_saturated_fraction) {
    char text[160];
    std::snprintf(text, sizeof text, "saturated: %.1f%% of the pixels are clipped (at most %.1f%% allowed)",
                  stats.saturated_fraction * 100, plan_.frame_check.max_saturated_fraction * 100);
    return CheckFailure{text};
  }
  if (highlight) {
    // A highlight frame is dark but for the mirrors' highlights: no black check. What can go wrong
    // is a camera that kept the lit frames' shutter (the highlights clip again), which its file says.
    const double wanted_s = *ParseShutterSpeed(plan_.highlight_shutter);  // checked with the plan
    if (meta.exposure_s > 0 && std::abs(std::log2(meta.exposure_s / wanted_s)) > 1.0 / 3) {
      char text[160];
      std::snprintf(text, sizeof text, "exposed %.6g s, not the highlight shutter %s (%.6g s)", meta.exposure_s,
                    plan_.highlight_shutter.c_str(), wanted_s);
      return CheckFailure{text};
    }
    return std::nullopt;
  }
  const bool black_check = !(plan_.frame_check.min_lit_over_ambient == 1 && plan_.frame_check.min_lit_increase == 0);
  if (light != nullptr && black_check) {
    const double ambient_high = ambient != nullptr ? ambient->high_level : 0;
    const double needed = ambient_high * plan_.frame_check.min_lit_over_ambient + plan_.frame_check.min_lit_increase;
    if (stats.high <= needed) {
      const char* what = light->kind == LightKind::kLed     ? "LED %d (%s) did not light?"
                         : light->kind == LightKind::kFlash ? "flash %d (%s) did not fire?"
                                                            : "the hand-held light at %d (%s) did not fire?";
      char question[96];
      std::snprintf(question, sizeof question, what, light->channel, light->name.c_str());
      char text[256];
      std::snprintf(text, sizeof text, "black frame: %s its %g%% level is %.0f, the ambient's %.0f (needs > %.0f)",
                    question, plan_.frame_check.check_percentile, stats.high, ambient_high, needed);
      return CheckFailure{text};
    }
  }
  return std::nullopt;
}

Status Sequencer::StoreFrame(int view, const LightInfo* light, bool highlight, const CaptureResult& capture,
                             const FrameExposure& exposure) {
  M23_ASSIGN_OR_RETURN(const fs::path view_dir, writer_->ViewFrameDir(view));
  FrameRecord record;
  record.view = view;
  record.light = light == nullptr ? kAmbientLight : light->channel;
  record.highlight = highlight;
  record.exposure = exposure;
  record.capture_time = UtcTimestampNow();
  std::set<std::string> used;
  for (const CapturedFile& file : capture.files) {
    std::string relative =
        SessionWriter::FramePath(view, record.light, fs::path(file.camera_name).extension().string(), highlight);
    if (!used.insert(relative).second) {
      return DeviceError("camera: the exposure gave two files of the same type (" + file.camera_name + ")", 0);
    }
    // Renamed into place and the folder synced before the journal line: a journaled frame's
    // files always exist (docs/session-format.md, "Crash and resume").
    std::error_code ec;
    fs::rename(file.path, writer_->session().dir() / relative, ec);
    if (ec) return IoError(file.path.string() + ": cannot move into " + relative + ": " + ec.message());
    record.files.push_back({relative, file.sha256, file.size_bytes});
  }
  M23_RETURN_IF_ERROR(SyncDirectory(view_dir));
  return writer_->AppendFrame(std::move(record));
}

// Whether two view lists are the same views: names, order, tied, and nominal poses within 1e-9
// (the manifest stores a pose's rotation as a matrix, so a pose read back is not bit for bit the
// one planned).
bool SameViews(const std::vector<ViewInfo>& a, const std::vector<ViewInfo>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (a[i].index != b[i].index || a[i].name != b[i].name || a[i].tied != b[i].tied) return false;
    const auto &sa = a[i].stage_angle_deg, &sb = b[i].stage_angle_deg;
    if (sa.has_value() != sb.has_value() || (sa && std::abs(*sa - *sb) > 1e-9)) return false;
    const auto &pa = a[i].nominal_cam_from_world, &pb = b[i].nominal_cam_from_world;
    if (pa.has_value() != pb.has_value()) return false;
    if (pa &&
        (pa->rotation.angularDistance(pb->rotation) > 1e-9 || (pa->translation - pb->translation).norm() > 1e-9)) {
      return false;
    }
  }
  return true;
}

// Whether the plan's lights are the session's. A session written before nominal positions were
// recorded in session.json (2026-12-20) has none: its lights match a plan's that differ only in them.
bool SameLights(const std::vector<LightInfo>& stored, std::vector<LightInfo> planned) {
  if (!RecordsNominalPositions(stored)) {
    for (LightInfo& l : planned) l.nominal_position.reset();
  }
  return stored == planned;
}

// Whether the plan's views, lights and settings are those of the session being resumed.
Status CheckResumable(const SessionHeader& stored, const SessionHeader& planned) {
  if (!SameViews(stored.views, planned.views)) {
    return InvalidInput("the plan's views differ from the session's (session.json: views); resume with the same rig");
  }
  if (!SameLights(stored.lights, planned.lights)) {
    return InvalidInput("the plan's lights differ from the session's (session.json: lights); resume with the same rig");
  }
  if (stored.camera.highlight_shutter != planned.camera.highlight_shutter) {
    return InvalidInput("the plan's highlight shutter ('" + planned.camera.highlight_shutter +
                        "') differs from the session's (session.json: camera.highlight_shutter, '" +
                        stored.camera.highlight_shutter + "'); resume with the same rig");
  }
  if (stored.camera.settings != planned.camera.settings) {
    return InvalidInput(
        "the plan's camera settings differ from the session's (session.json: camera.settings); resume with the same "
        "rig");
  }
  return Status::Ok();
}

}  // namespace

CaptureSessionResult RunSequencer(const CapturePlan& plan, const SequencerDevices& devices,
                                  const SessionTarget& target) {
  const Clock::time_point start = Clock::now();
  auto log = GetLogger("capture");
  CaptureSessionResult result;
  result.session_dir = target.dir;
  auto fail = [&](Status status) {
    result.outcome = CaptureOutcome::kFailed;
    result.message = status.ToString();
    result.status = std::move(status);
    result.total_s = MsSince(start) / 1000;
    return result;
  };
  M23_CHECK(devices.camera != nullptr) << "RunSequencer needs a camera";
  if (Status s = plan.Check(); !s.ok()) return fail(s);
  bool needs_controller = false, handheld = false;
  for (const LightInfo& light : plan.lights) {
    needs_controller = needs_controller || light.kind != LightKind::kHandheld;
    handheld = handheld || light.kind == LightKind::kHandheld;
  }
  if (needs_controller && devices.lights == nullptr) {
    return fail(InvalidInput("plan.lights: led and flash lights need a light controller, and none is connected"));
  }
  if (handheld && plan.handheld_trigger_channel >= 0 && devices.lights == nullptr) {
    return fail(
        InvalidInput("plan.handheld_trigger_channel: the flash fires through the light controller, and none "
                     "is connected"));
  }
  if (plan.views.size() > 1 && devices.stage == nullptr) {
    return fail(InvalidInput("plan.views: several views need a stage (turntable or operator prompt)"));
  }
  SequencerDevices used = devices;
  std::optional<IntervalOperator> interval_operator;
  if (handheld && used.person == nullptr) {
    if (plan.handheld_interval_ms == 0) {
      return fail(InvalidInput("plan.handheld_interval_ms: hand-held lights need an operator prompt or an interval"));
    }
    interval_operator.emplace(plan.handheld_interval_ms, devices.stop);
    used.person = &*interval_operator;
  }

  const SessionHeader planned = MakeSessionHeader(plan, *devices.camera, target.rig_name);
  std::unique_ptr<SessionWriter> writer;
  std::error_code ec;
  if (fs::exists(target.dir / "session.json", ec)) {
    auto resumed = SessionWriter::Resume(target.dir);
    if (!resumed.ok()) return fail(resumed.status());
    writer = std::move(resumed).value();
    if (Status s = CheckResumable(writer->session().header(), planned); !s.ok()) return fail(s);
  } else {
    auto created = SessionWriter::Create(target.dir, planned, target.rig_toml);
    if (!created.ok()) return fail(created.status());
    writer = std::move(created).value();
  }

  Sequencer sequencer(plan, used, &result);
  const Status run = sequencer.Run(writer.get());  // the lights are off when this returns
  result.status = run;
  result.total_s = MsSince(start) / 1000;
  Status recorded;
  if (run.ok()) {
    result.outcome = CaptureOutcome::kComplete;
    recorded = writer->SetStatus(SessionStatus::kComplete);
  } else if (run.code() == StatusCode::kCancelled) {
    result.outcome = CaptureOutcome::kInterrupted;
    result.message = "interrupted: " + run.message() + "; resume with the same session folder to finish it";
    recorded = writer->SetStatus(SessionStatus::kInterrupted, run.message());
  } else {
    result.outcome = CaptureOutcome::kFailed;
    result.message = run.ToString();
    recorded = writer->SetStatus(SessionStatus::kFailed, run.ToString());
  }
  if (!recorded.ok()) {
    result.outcome = CaptureOutcome::kFailed;
    result.message += (result.message.empty() ? "" : "; ") + std::string("recording the session's status failed: ") +
                      recorded.ToString();
    if (result.status.ok()) result.status = recorded;
  }
  log->info("{}", result.BriefReport());
  return result;
}

}  // namespace m23
