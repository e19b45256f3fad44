#include "capture/capture_job.h"

#include <iostream>

#include "capture/rig_devices.h"
#include "core/file_util.h"
#include "core/logging.h"

namespace m23 {

namespace fs = std::filesystem;

namespace {

CaptureSessionResult FailedResult(const Status& status, const fs::path& dir) {
  CaptureSessionResult result;
  result.outcome = CaptureOutcome::kFailed;
  result.status = status;
  result.message = status.message();
  result.session_dir = dir;
  return result;
}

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
  plan.highlight_shutter = rig.capture.highlight_shutter;
  plan.handheld_trigger_channel = rig.handheld_trigger_channel;
  plan.nominal_poses = NominalViewPoses(rig);
  plan.views_tied = !plan.nominal_poses.empty();
  if (rig.stage.kind != "none") plan.view_angles_deg = rig.stage.ViewAngles(rig.capture.views);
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
  RigDeviceOptions device_options;
  device_options.rig_file = rig_file;
  device_options.render_executable = options.render_executable;
  device_options.firmware_elf = options.firmware_elf;
  device_options.sim_speed = options.sim_speed;
  auto prepared = RigDevices::Prepare(rig, device_options);
  if (!prepared.ok()) return FailedResult(prepared.status(), options.session_dir);
  const std::unique_ptr<RigDevices> rig_devices = std::move(*prepared);
  log->info("{}", rig_devices->Description());
  std::unique_ptr<LightController> lights;
  if (rig.use_controller) {
    auto opened = OpenLightController(rig_devices->controller());
    if (!opened.ok()) return FailedResult(opened.status(), options.session_dir);
    lights = std::move(*opened);
  }
  auto camera = OpenCamera(rig_devices->camera());
  if (!camera.ok()) return FailedResult(camera.status(), options.session_dir);

  auto stage = OpenViewStage(rig, lights.get(), in, out);
  if (!stage.ok()) return FailedResult(stage.status(), options.session_dir);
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
  devices.stage = stage->get();
  devices.person = person.get();
  devices.stop = stop;
  SessionTarget target;
  target.dir = options.session_dir;
  target.rig_name = rig.name;
  target.rig_toml = rig.text;
  CaptureSessionResult result = RunSequencer(plan, devices, target);

  if (result.usable()) {
    // The virtual scene's truth, for evaluation (nothing on a real rig).
    if (Status truth = rig_devices->WriteTruth(options.session_dir); !truth.ok()) {
      log->warn("the session is complete, but its truth could not be written: {}", truth.message());
      result.message += " (the virtual scene's truth could not be written: " + truth.message() + ")";
    }
  }
  return result;
}

}  // namespace m23
