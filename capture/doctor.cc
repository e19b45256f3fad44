#include "capture/doctor.h"

#include <fmt/format.h>
#include <grp.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <sstream>

#include "capture/capture_job.h"
#include "capture/rig_config.h"
#include "capture/rig_devices.h"
#include "core/file_util.h"
#include "drivers/camera/camera.h"
#include "drivers/light/light_controller.h"
#include "drivers/stage/turntable.h"

namespace m23 {

namespace fs = std::filesystem;

namespace {

DoctorCheck Pass(std::string name, std::string detail) {
  return {std::move(name), true, false, std::move(detail), ""};
}
DoctorCheck Fail(std::string name, std::string detail, std::string advice) {
  return {std::move(name), false, false, std::move(detail), std::move(advice)};
}
DoctorCheck Skip(std::string name, std::string detail) {
  return {std::move(name), true, true, std::move(detail), ""};
}

// "usb:001,007" -> /dev/bus/usb/001/007.
std::optional<fs::path> UsbDeviceNode(const std::string& port) {
  unsigned bus = 0, device = 0;
  if (std::sscanf(port.c_str(), "usb:%u,%u", &bus, &device) != 2) return std::nullopt;
  return fs::path(fmt::format("/dev/bus/usb/{:03d}/{:03d}", bus, device));
}

// Which group owns a device node, for "join group X".
std::string GroupOf(const fs::path& path) {
  struct stat st {};
  if (stat(path.c_str(), &st) != 0) return "";
  const struct group* g = getgrgid(st.st_gid);
  return g ? g->gr_name : std::to_string(st.st_gid);
}

}  // namespace

bool DoctorReport::ok() const {
  for (const DoctorCheck& c : checks) {
    if (!c.ok) return false;
  }
  return true;
}

std::string DoctorReport::ToText() const {
  std::ostringstream out;
  for (const DoctorCheck& c : checks) {
    out << (c.skipped ? "n/a " : c.ok ? "ok  " : "FAIL") << "  " << c.name;
    if (!c.detail.empty()) out << ": " << c.detail;
    out << "\n";
    if (!c.ok && !c.advice.empty()) out << "      -> " << c.advice << "\n";
  }
  out << (ok() ? "all checks passed\n" : "some checks failed: fix them before capturing\n");
  return out.str();
}

Json DoctorReport::ToJson() const {
  Json list = Json::array();
  for (const DoctorCheck& c : checks) {
    list.push_back(
        {{"name", c.name}, {"ok", c.ok}, {"skipped", c.skipped}, {"detail", c.detail}, {"advice", c.advice}});
  }
  return {{"ok", ok()}, {"checks", list}};
}

std::vector<std::string> ProcessesHolding(const fs::path& device) {
  std::vector<std::string> holders;
  std::error_code error;
  const fs::path target = fs::weakly_canonical(device, error);
  for (const auto& proc : fs::directory_iterator("/proc", error)) {
    const std::string pid = proc.path().filename().string();
    if (pid.find_first_not_of("0123456789") != std::string::npos || pid == std::to_string(getpid())) continue;
    std::error_code fd_error;
    for (const auto& fd : fs::directory_iterator(proc.path() / "fd", fd_error)) {
      std::error_code link_error;
      if (fs::read_symlink(fd.path(), link_error) == target && !link_error) {
        std::ifstream comm(proc.path() / "comm");
        std::string name;
        std::getline(comm, name);
        holders.push_back(name + " (pid " + pid + ")");
        break;
      }
    }
  }
  return holders;
}

namespace {

using Checks = std::vector<DoctorCheck>;

// Detection, a port no other process holds; true when the configured camera is among those found.
bool CheckCameraFound(const CameraOptions& camera_options, Checks* checks) {
  auto detected = DetectCameras(camera_options);
  bool camera_found = false;
  if (!detected.ok()) {
    checks->push_back(Fail("camera detected", detected.status().message(), "check libgphoto2's installation"));
  } else {
    std::string names;
    for (const CameraInfo& c : *detected) {
      const bool model_ok = camera_options.model.empty() || c.model == camera_options.model;
      const bool port_ok = camera_options.port.empty() || c.port == camera_options.port;
      camera_found |= model_ok && port_ok;
      names += (names.empty() ? "" : ", ") + c.model + " on " + c.port;
    }
    if (camera_found) {
      checks->push_back(Pass("camera detected", names));
    } else {
      checks->push_back(Fail("camera detected", names.empty() ? "no camera found" : "found only: " + names,
                             "connect the camera by USB, switch it on, set it to PC/PTP mode and disable auto "
                             "power-off; `merge23d rig camera list` shows what libgphoto2 sees"));
    }
  }
  if (const auto node = UsbDeviceNode(camera_options.port)) {
    const auto holders = ProcessesHolding(*node);
    if (holders.empty()) {
      checks->push_back(Pass("camera not claimed", "no other process holds " + node->string()));
    } else {
      std::string list;
      for (const std::string& h : holders) list += (list.empty() ? "" : ", ") + h;
      checks->push_back(Fail("camera not claimed", node->string() + " is held by " + list,
                             "close that program (a desktop's gvfs-gphoto2-volume-monitor or gvfsd-gphoto2 mounts "
                             "cameras: unmount it in the file manager or stop those services)"));
    }
  } else {
    checks->push_back(Skip("camera not claimed", camera_options.port.empty()
                                                     ? "no fixed USB port configured"
                                                     : camera_options.port + " is not a USB port"));
  }
  return camera_found;
}

// Opens the camera: battery, card, and each of the profile's settings applied.
void CheckCameraOpens(const CameraOptions& camera_options, const RigConfig& rig, const fs::path& rig_file,
                      Checks* checks) {
  auto camera = OpenCamera(camera_options);
  if (!camera.ok()) {
    checks->push_back(Fail("camera opens", camera.status().message(), "see the message; then retry"));
    return;
  }
  checks->push_back(Pass("camera opens", (*camera)->info().model + " on " + (*camera)->info().port));
  auto battery = (*camera)->GetSetting("batterylevel");
  if (battery.ok()) {
    checks->push_back(Pass("camera battery", battery->value));
  } else {
    checks->push_back(Skip("camera battery", "not reported by this camera"));
  }
  auto summary = (*camera)->Summary();
  std::string free_space;
  if (summary.ok()) {
    std::istringstream lines(*summary);
    for (std::string line; std::getline(lines, line);) {
      if (line.find("Free Space") != std::string::npos) free_space += (free_space.empty() ? "" : "; ") + line;
    }
  }
  if (!free_space.empty()) {
    checks->push_back(Pass("camera card", free_space));
  } else {
    checks->push_back(Skip("camera card", "free space not reported by this camera"));
  }
  for (const auto& [name, value] : rig.camera_settings) {
    const Status set = (*camera)->SetSetting(name, value);
    if (set.ok()) {
      checks->push_back(Pass("camera setting " + name, value));
    } else {
      checks->push_back(
          Fail("camera setting " + name, set.message(),
               "change [camera.settings] " + name + " in " + rig_file.string() + " to a value the camera offers"));
    }
  }
  // The highlight frames' shutter, then the lit frames' again (the profile requires one).
  if (const std::string& highlight = rig.capture.highlight_shutter; !highlight.empty()) {
    const Status set = (*camera)->SetSetting("shutter", highlight);
    std::string lit;
    for (const auto& [name, value] : rig.camera_settings)
      if (name == "shutter") lit = value;
    const Status back = lit.empty() ? Status::Ok() : (*camera)->SetSetting("shutter", lit);
    if (!set.ok()) {
      checks->push_back(Fail("highlight shutter", set.message(),
                             "change [capture] highlight_shutter in " + rig_file.string() +
                                 " to a shutter the camera offers (many bodies stop at 1/4000)"));
    } else if (!back.ok()) {
      checks->push_back(Fail("highlight shutter", "setting the lit frames' shutter " + lit + " back: " + back.message(),
                             "check the camera"));
    } else {
      checks->push_back(Pass("highlight shutter", highlight + ", and " + lit + " back"));
    }
  }
}

// A serial port that exists and that this user may open.
void CheckControllerPort(const LightControllerOptions& controller_options, Checks* checks) {
  if (controller_options.port.empty() || controller_options.kind != "serial") return;
  const fs::path port = controller_options.port;
  if (!fs::exists(port)) {
    checks->push_back(Fail("controller port", port.string() + " does not exist",
                           "plug the controller in; `merge23d rig ports` lists the serial ports"));
  } else if (access(port.c_str(), R_OK | W_OK) != 0) {
    const std::string group = GroupOf(port);
    checks->push_back(Fail("controller port", port.string() + " is not readable and writable by this user",
                           "join its group: sudo usermod -aG " + group + " $USER, then log in again"));
  } else {
    checks->push_back(Pass("controller port", port.string()));
  }
}

// Lights one channel and asks the controller (and on the virtual rig the simulated pin) whether it is lit.
Status CheckChannelLights(LightController* controller, int channel, const RigDevices& devices, std::string* detail) {
  Status lit = controller->Light(channel);
  if (lit.ok()) {
    auto status = controller->GetStatus();
    if (!status.ok()) {
      lit = status.status();
    } else if (status->lit_channel != channel) {
      lit = DeviceError(fmt::format("the controller reports channel {} lit", status->lit_channel), 0);
    }
  }
  if (lit.ok()) {  // the pin itself, where the rig lets us see it
    if (std::optional<Status> pin = devices.CheckPinHigh(channel)) {
      lit = *pin;
      *detail = "pin high";
    }
  }
  (void)controller->AllOff();
  return lit;
}

// The turntable homes (and on the virtual rig, the pulses counted on its pins put it at home too),
// then turns to the first view's angle.
void CheckTurntable(const RigConfig& rig, const RigDevices& devices, LightController* controller, Checks* checks) {
  if (rig.stage.kind == "none") {
    checks->push_back(
        Skip("turntable", rig.capture.views > 1 ? "no [stage]: the operator turns the object" : "one view"));
    return;
  }
  auto table = OpenTurntable(rig.stage, controller);
  if (!table.ok()) {
    checks->push_back(Fail("turntable", table.status().message(), "flash the controller's firmware; check [stage]"));
    return;
  }
  const auto start = std::chrono::steady_clock::now();
  if (Status homed = (*table)->Home(); !homed.ok()) {
    checks->push_back(Fail("turntable homes", homed.message(),
                           "check the home switch's wiring (closes to ground at home) and the motor driver's power"));
    return;
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::string detail = fmt::format("homed in {:.1f} s", seconds);
  if (const auto pulses = devices.SimulatedTurntableSteps()) {
    if (*pulses % rig.stage.steps_per_rev != 0) {
      checks->push_back(Fail("turntable homes",
                             fmt::format("the controller says homed, but the pulses on the simulated pins put the "
                                         "table {} steps from its switch",
                                         *pulses % rig.stage.steps_per_rev),
                             "a firmware bug: see firmware/stage.c"));
      return;
    }
    detail += ", the simulated pins agree";
  }
  checks->push_back(Pass("turntable homes", detail));
}

// The controller answers, and each of the rig's controlled lights lights.
void CheckController(const RigConfig& rig, const RigDevices& devices, Checks* checks) {
  const LightControllerOptions& controller_options = devices.controller();
  if (!rig.use_controller) {
    checks->push_back(Skip("light controller", "hand-held mode without a controller"));
    return;
  }
  CheckControllerPort(controller_options, checks);
  auto controller = OpenLightController(controller_options);
  if (!controller.ok()) {
    checks->push_back(Fail("controller hello", controller.status().message(), "see the message above"));
    return;
  }
  const LightControllerInfo& info = (*controller)->info();
  checks->push_back(
      Pass("controller hello", fmt::format("firmware {} (protocol {}), {} channels on {}", info.firmware_version,
                                           info.protocol_version, info.channel_count, info.port)));
  for (const LightInfo& light : rig.lights) {
    if (light.kind == LightKind::kHandheld) continue;
    const std::string name = "channel " + std::to_string(light.channel) + " lights";
    std::string detail;
    const Status lit = CheckChannelLights(controller->get(), light.channel, devices, &detail);
    if (lit.ok()) {
      checks->push_back(Pass(name, detail.empty() ? "the controller reports it lit" : detail));
    } else {
      checks->push_back(Fail(name, lit.message(), "check the LED's wiring and the channel in [lights]"));
    }
  }
  if (const int trigger = rig.handheld_trigger_channel; trigger >= 0) {
    // The hand-held flash's sync cord: the channel arms (the camera's X-sync fires it).
    const std::string name = "flash trigger channel " + std::to_string(trigger) + " arms";
    Status armed = (*controller)->Arm(trigger);
    if (armed.ok()) {
      auto status = (*controller)->GetStatus();
      if (!status.ok()) {
        armed = status.status();
      } else if (status->armed_channel != trigger) {
        armed = DeviceError(fmt::format("the controller reports channel {} armed", status->armed_channel), 0);
      }
    }
    (void)(*controller)->AllOff();
    checks->push_back(armed.ok() ? Pass(name, "the controller reports it armed")
                                 : Fail(name, armed.message(), "check lights.trigger_channel and the sync cord"));
  }
  CheckTurntable(rig, devices, controller->get(), checks);
}

// Room for a whole session (its frames at the profile's expected size, plus 10 %) where it will be written.
void CheckDisk(const RigConfig& rig, const fs::path& session_parent, Checks* checks) {
  const int frames = MakeCapturePlan(rig).FrameCount();
  const double needed_mb = frames * rig.capture.expected_frame_mb * 1.1;
  std::error_code error;
  const fs::path where = fs::absolute(session_parent, error);
  const StatusOr<uint64_t> free_bytes = FreeBytes(where);
  if (!free_bytes.ok()) {
    checks->push_back(Fail("disk space", free_bytes.status().message(), "check the folder exists"));
    return;
  }
  const double free_mb = static_cast<double>(*free_bytes) / 1e6;
  const std::string detail = fmt::format("{:.0f} MB free in {}, the session needs about {:.0f} MB ({} frames)", free_mb,
                                         where.string(), needed_mb, frames);
  if (free_mb >= needed_mb) {
    checks->push_back(Pass("disk space", detail));
  } else {
    checks->push_back(Fail("disk space", detail, "free some space or write the session elsewhere"));
  }
}

}  // namespace

DoctorReport RunRigDoctor(const DoctorOptions& options) {
  DoctorReport report;
  Checks* checks = &report.checks;
  auto loaded = LoadRigConfig(options.rig_file);
  if (!loaded.ok()) {
    checks->push_back(Fail("rig profile", loaded.status().message(), "fix the field named above"));
    return report;
  }
  const RigConfig& rig = *loaded;
  checks->push_back(Pass("rig profile", options.rig_file.string() + (rig.is_virtual ? " (virtual rig)" : "")));

  RigDeviceOptions device_options;
  device_options.rig_file = options.rig_file;
  device_options.render_executable = options.render_executable;
  device_options.firmware_elf = options.firmware_elf;
  auto prepared = RigDevices::Prepare(rig, device_options);
  if (!prepared.ok()) {
    checks->push_back(Fail("virtual rig", prepared.status().message(), "run scripts/install-deps, then rebuild"));
    return report;
  }
  const std::unique_ptr<RigDevices> devices = std::move(*prepared);
  if (devices->is_virtual())
    checks->push_back(Pass("virtual rig", "firmware in simavr on " + devices->controller().port));
  const CameraOptions& camera_options = devices->camera();
  if (CheckCameraFound(camera_options, checks)) CheckCameraOpens(camera_options, rig, options.rig_file, checks);
  CheckController(rig, *devices, checks);
  CheckDisk(rig, options.session_parent, checks);
  return report;
}

}  // namespace m23
