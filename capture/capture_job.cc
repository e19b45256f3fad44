#include "capture/capture_job.h"

#include <fmt/format.h>
#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <iostream>

#include "capture/virtual/scene.h"
#include "capture/virtual/virtual_rig.h"
#include "core/file_util.h"
#include "core/logging.h"

namespace m23 {

namespace fs = std::filesystem;

namespace {

// The virtual turntable: what the next exposures show.
class VirtualStage final : public Stage {
 public:
  explicit VirtualStage(virtual_rig::VirtualRig* rig) : rig_(rig) {}
  Status MoveToView(int view, const std::string&) override { return rig_->SetView(view); }

 private:
  virtual_rig::VirtualRig* rig_;
};

CaptureSessionResult FailedResult(const Status& status, const fs::path& dir) {
  CaptureSessionResult result;
  result.outcome = CaptureOutcome::kFailed;
  result.status = status;
  result.message = status.message();
  result.session_dir = dir;
  return result;
}

// A temporary working directory, removed with its owner.
class TempDir {
 public:
  static StatusOr<TempDir> Make(const std::string& prefix) {
    std::string pattern = (fs::temp_directory_path() / (prefix + "XXXXXX")).string();
    if (!mkdtemp(pattern.data())) return IoError("cannot create a temporary directory " + pattern);
    return TempDir(pattern);
  }
  TempDir(TempDir&& other) noexcept : path_(std::move(other.path_)) { other.path_.clear(); }
  ~TempDir() {
    std::error_code ignored;
    if (!path_.empty()) fs::remove_all(path_, ignored);
  }
  const fs::path& path() const { return path_; }

 private:
  explicit TempDir(fs::path path) : path_(std::move(path)) {}
  fs::path path_;
};

}  // namespace

Status CaptureJobOptions::Check() const {
  if (session_dir.empty()) return InvalidInput("capture: give the session folder (--out, or --resume SESSION)");
  if (!resume && rig_file.empty()) return InvalidInput("capture: give the rig profile (--rig FILE)");
  if (resume && !fs::exists(session_dir / "session.json")) {
    return NotFound("capture --resume: " + session_dir.string() + " holds no session (no session.json)");
  }
  if (!resume && fs::exists(session_dir / "session.json")) {
    return InvalidInput("capture: " + session_dir.string() +
                        " already holds a session; continue it with --resume, or choose another folder");
  }
  M23_RETURN_IF_ERROR(virtual_rig::CheckSimSpeed(sim_speed, "capture"));
  return Status::Ok();
}

CapturePlan MakeCapturePlan(const RigConfig& rig) {
  CapturePlan plan;
  plan.views.clear();
  for (int v = 0; v < rig.capture.views; ++v) {
    if (!rig.capture.view_names.empty()) {
      plan.views.push_back(rig.capture.view_names[v]);
    } else {
      char name[16];
      std::snprintf(name, sizeof name, "v%02d", v);
      plan.views.push_back(name);
    }
  }
  plan.lights = rig.lights;
  for (const auto& [name, value] : rig.camera_settings) plan.camera_settings[name] = value;
  plan.ambient_frame = rig.capture.ambient_frame;
  plan.frame_check = rig.capture.frames;
  plan.handheld_interval_ms = rig.capture.handheld_interval_ms;
  if (rig.is_virtual) {
    // The virtual turntable's positions: what a real rig's stage will record (issue 19).
    for (int v = 0; v < rig.capture.views; ++v)
      plan.nominal_poses.push_back(virtual_rig::TurntablePose(*rig.virtual_scene, v));
    plan.views_tied = true;
  }
  return plan;
}

CaptureSessionResult RunCaptureJob(const CaptureJobOptions& options) {
  auto log = GetLogger("capture");
  if (Status s = options.Check(); !s.ok()) return FailedResult(s, options.session_dir);
  const fs::path rig_file =
      options.resume && options.rig_file.empty() ? options.session_dir / "rig.toml" : options.rig_file;
  auto loaded = LoadRigConfig(rig_file);
  if (!loaded.ok()) return FailedResult(loaded.status(), options.session_dir);
  const RigConfig& rig = *loaded;
  const CapturePlan plan = MakeCapturePlan(rig);
  if (Status s = plan.Check(); !s.ok())
    return FailedResult(InvalidInput(rig_file.string() + ": " + s.message()), options.session_dir);

  std::istream& in = options.in ? *options.in : std::cin;
  std::ostream& out = options.out ? *options.out : std::cout;
  std::atomic<bool> local_stop{false};
  std::atomic<bool>* stop = options.stop ? options.stop : &local_stop;
  std::unique_ptr<StopSignals> signals;
  if (options.install_signals) signals = InstallStopSignals(stop);

  // The devices: the virtual rig's (simulated firmware, virtual camera) or the real ones.
  std::optional<TempDir> work;
  std::unique_ptr<virtual_rig::VirtualRig> virtual_rig;
  CameraOptions camera_options = rig.camera;
  LightControllerOptions controller_options = rig.controller;
  if (rig.is_virtual) {
    // Working folders of virtual rigs whose capture was killed (-9): their pid is gone.
    std::error_code list_error;
    for (const auto& entry : fs::directory_iterator(fs::temp_directory_path(), list_error)) {
      const std::string name = entry.path().filename().string();
      const std::string prefix = "merge23d-virtual-rig-";
      if (name.rfind(prefix, 0) != 0) continue;
      const pid_t pid = static_cast<pid_t>(std::atol(name.c_str() + prefix.size()));
      if (pid > 0 && pid != getpid() && kill(pid, 0) != 0 && errno == ESRCH) {
        std::error_code ignored;
        fs::remove_all(entry.path(), ignored);
      }
    }
    auto dir = TempDir::Make("merge23d-virtual-rig-" + std::to_string(getpid()) + "-");
    if (!dir.ok()) return FailedResult(dir.status(), options.session_dir);
    work.emplace(std::move(*dir));
    virtual_rig::VirtualRigOptions v;
    v.dir = work->path();
    v.rig_file = fs::absolute(rig_file);
    v.render_executable = options.render_executable;
    v.firmware_elf = options.firmware_elf;
    v.sim_speed = options.sim_speed;
    auto started = virtual_rig::VirtualRig::Start(v);
    if (!started.ok()) return FailedResult(started.status(), options.session_dir);
    virtual_rig = std::move(*started);
    camera_options = virtual_rig->camera_options(rig.camera);
    controller_options.port = virtual_rig->light_port();
    log->info("virtual rig: firmware on {}, camera at {}", virtual_rig->light_port(),
              virtual_rig->camera_root().string());
  }
  std::unique_ptr<LightController> lights;
  if (rig.use_controller) {
    auto opened = OpenLightController(controller_options);
    if (!opened.ok()) return FailedResult(opened.status(), options.session_dir);
    lights = std::move(*opened);
  }
  auto camera = OpenCamera(camera_options);
  if (!camera.ok()) return FailedResult(camera.status(), options.session_dir);

  std::unique_ptr<Stage> stage;
  if (virtual_rig) {
    stage = std::make_unique<VirtualStage>(virtual_rig.get());
  } else if (plan.views.size() > 1) {
    stage = std::make_unique<PromptStage>(in, out);
  } else {
    stage = std::make_unique<FixedStage>();
  }
  std::unique_ptr<Operator> person;
  if (rig.light_mode == LightKind::kHandheld) {
    if (rig.capture.handheld_interval_ms > 0) {
      person = std::make_unique<IntervalOperator>(rig.capture.handheld_interval_ms, stop);
    } else {
      person = std::make_unique<PromptOperator>(in, out);
    }
  }

  SequencerDevices devices;
  devices.camera = camera->get();
  devices.lights = lights.get();
  devices.stage = stage.get();
  devices.person = person.get();
  devices.stop = stop;
  SessionTarget target;
  target.dir = options.session_dir;
  target.rig_name = rig.name;
  target.rig_toml = rig.text;
  CaptureSessionResult result = RunSequencer(plan, devices, target);

  if (result.usable() && virtual_rig) {
    // The scene's truth, for evaluation: light directions and intensities, object pose, normals.
    auto scene = virtual_rig::VirtualScene::Create(*rig.virtual_scene);
    Status truth = scene.ok() ? (*scene)->WriteTruth(options.session_dir) : scene.status();
    if (!truth.ok()) {
      log->warn("the session is complete, but its truth could not be written: {}", truth.message());
      result.message += " (the virtual scene's truth could not be written: " + truth.message() + ")";
    }
  }
  return result;
}

}  // namespace m23
