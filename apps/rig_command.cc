// merge23d rig: the rig's devices by hand (ports, lights, camera).
#include <fmt/format.h>
#include <unistd.h>  // environ

#include <cmath>
#include <iostream>
#include <map>
#include <thread>

#include "apps/command.h"
#include "capture/camera_command.h"
#include "capture/doctor.h"
#include "capture/rig_config.h"
#include "capture/virtual/scene.h"
#include "capture/virtual/shot.h"
#include "core/config.h"
#include "core/json.h"
#include "drivers/light/light_controller.h"
#include "drivers/light/port_list.h"
#include "drivers/stage/turntable.h"
#ifdef M23_HAVE_LIGHT_SIM
#include "firmware/sim/light_sim.h"
#endif

namespace m23::apps {
namespace {

Status RunPorts(bool json) {
  M23_ASSIGN_OR_RETURN(const auto ports, ListSerialPorts());
  Json list = Json::array();
  for (const auto& p : ports) {
    list.push_back({{"path", p.path},
                    {"description", p.description},
                    {"transport", p.transport},
                    {"usb_vid", p.usb_vid},
                    {"usb_pid", p.usb_pid},
                    {"serial_number", p.serial_number},
                    {"manufacturer", p.manufacturer}});
    if (!json) {
      std::cout << p.path << "  " << p.transport;
      if (p.usb_vid >= 0) std::cout << fmt::format("  {:04x}:{:04x}", p.usb_vid, p.usb_pid);
      if (!p.serial_number.empty()) std::cout << "  serial " << p.serial_number;
      if (!p.description.empty()) std::cout << "  " << p.description;
      std::cout << "\n";
    }
  }
  if (json)
    PrintJson(DumpJson(list));
  else if (ports.empty())
    std::cout << "no serial ports found\n";
  return Status::Ok();
}

struct LightsArgs {
  LightControllerOptions options;
  bool sim = false;
  std::string firmware;
  std::vector<std::string> action;
  bool json = false;
};

Json StatusJson(const LightControllerInfo& info, const LightStatus& s) {
  return {{"port", info.port},
          {"firmware", info.firmware_version},
          {"channels", info.channel_count},
          {"lit_channel", s.lit_channel},
          {"armed_channel", s.armed_channel},
          {"on_time_ms", s.on_time_ms},
          {"total_on_time_ms", s.total_on_time_ms},
          {"uptime_ms", s.uptime_ms},
          {"faults", s.fault_names},
          {"heat_fraction", s.heat_fraction},
          {"hottest_channel", s.hottest_channel},
          {"resets_seen", s.resets_seen},
          {"resends", s.resends}};
}

// The controller a `rig lights` / `rig stage` command talks to: the one on --port (or found by
// VID/PID), or with --sim the real firmware in simavr, started here (kept alive by `sim`).
struct CommandController {
#ifdef M23_HAVE_LIGHT_SIM
  std::unique_ptr<firmware::LightSim> sim;
#endif
  std::unique_ptr<LightController> controller;
};

StatusOr<CommandController> OpenCommandController(LightsArgs args) {
  CommandController out;
#ifdef M23_HAVE_LIGHT_SIM
  if (args.sim) {
    firmware::LightSimOptions sim_options;
    sim_options.firmware_elf = args.firmware.empty() ? M23_FIRMWARE_ELF : args.firmware;
    std::string error;
    out.sim = firmware::LightSim::Create(sim_options, &error);
    if (!out.sim) return InvalidInput("--sim: " + error);
    out.sim->Start();
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    args.options.port = out.sim->pty_name();
    args.options.banner_timeout_ms = 0;
  }
#else
  if (args.sim) return InvalidInput("--sim: this build has no firmware simulator (install simavr and gcc-avr)");
#endif
  M23_ASSIGN_OR_RETURN(out.controller, OpenLightController(args.options));
  return out;
}

Status RunLights(LightsArgs args) {
  if (args.action.empty()) return InvalidInput("rig lights: give an action: hello, status, on N, off, flash MS");
  const std::string& verb = args.action[0];
  auto number = [&](const char* what) -> StatusOr<int> {
    if (args.action.size() != 2)
      return InvalidInput(fmt::format("rig lights {}: expected one number ({})", verb, what));
    try {
      size_t used = 0;
      const int value = std::stoi(args.action[1], &used);
      if (used == args.action[1].size()) return value;
    } catch (const std::exception&) {
    }
    return InvalidInput(fmt::format("rig lights {}: '{}' is not a number ({})", verb, args.action[1], what));
  };
  M23_ASSIGN_OR_RETURN(CommandController opened, OpenCommandController(args));
  LightController* controller = opened.controller.get();
  const LightControllerInfo& info = controller->info();
  if (verb == "hello") {
    const Json j = {{"port", info.port},
                    {"protocol", info.protocol_version},
                    {"firmware", info.firmware_version},
                    {"channels", info.channel_count},
                    {"flash", info.has_flash},
                    {"shutter", info.has_shutter},
                    {"xsync", info.has_xsync},
                    {"thermal", info.has_thermal},
                    {"stage", info.has_stage},
                    {"boot_count", info.boot_count}};
    if (args.json)
      PrintJson(DumpJson(j));
    else
      std::cout << DumpJson(j, 2) << "\n";
    return Status::Ok();
  }
  if (verb == "on") {
    M23_ASSIGN_OR_RETURN(const int channel, number("channel"));
    M23_RETURN_IF_ERROR(controller->Light(channel));
  } else if (verb == "off") {
    M23_RETURN_IF_ERROR(controller->AllOff());
  } else if (verb == "flash") {
    M23_ASSIGN_OR_RETURN(const int ms, number("milliseconds"));
    M23_RETURN_IF_ERROR(controller->Flash(ms));
  } else if (verb != "status") {
    return InvalidInput("rig lights: unknown action '" + verb + "' (expected hello, status, on N, off, flash MS)");
  }
  M23_ASSIGN_OR_RETURN(const LightStatus status, controller->GetStatus());
  const Json j = StatusJson(info, status);
  if (args.json)
    PrintJson(DumpJson(j));
  else
    std::cout << DumpJson(j, 2) << "\n";
  return Status::Ok();
}

struct StageArgs {
  LightsArgs controller;
  std::string rig;  // its [stage] (and [lights.controller] unless --port/--sim)
  std::vector<std::string> action;
};

Json TurntableJson(const TurntableOptions& options, const StageReport& r) {
  return {{"homed", r.homed},
          {"moving", r.moving},
          {"homing", r.homing},
          {"motor_enabled", r.enabled},
          {"home_switch", r.home_switch},
          {"steps", r.position_steps},
          {"angle_deg", options.DegreesOf(r.position_steps)},
          {"target_steps", r.target_steps},
          {"speed_sps", r.speed_sps},
          {"last_result", r.last_result_name}};
}

// `rig stage home | move DEG | status`: the turntable on the light controller, in degrees.
Status RunStage(StageArgs args) {
  if (args.action.empty()) return InvalidInput("rig stage: give an action: home, move DEG, status");
  const std::string& verb = args.action[0];
  TurntableOptions options;
  options.kind = "controller";
  if (!args.rig.empty()) {
    M23_ASSIGN_OR_RETURN(const RigConfig rig, LoadRigConfig(args.rig));
    options = rig.stage;
    if (options.kind == "none") return InvalidInput("rig stage: " + args.rig + ": [stage] kind is \"none\"");
    if (options.kind == "controller" && args.controller.options.port.empty() && !args.controller.sim) {
      args.controller.options = rig.controller;
    }
  }
  double angle = 0;
  if (verb == "move") {
    if (args.action.size() != 2) return InvalidInput("rig stage move: expected the angle in degrees (move DEG)");
    try {
      size_t used = 0;
      angle = std::stod(args.action[1], &used);
      if (used != args.action[1].size() || !std::isfinite(angle)) throw std::invalid_argument(args.action[1]);
    } catch (const std::exception&) {
      return InvalidInput("rig stage move: '" + args.action[1] + "' is not an angle in degrees");
    }
  } else if (verb != "home" && verb != "status") {
    return InvalidInput("rig stage: unknown action '" + verb + "' (expected home, move DEG, status)");
  } else if (args.action.size() != 1) {
    return InvalidInput("rig stage " + verb + ": takes no argument");
  }
  M23_ASSIGN_OR_RETURN(CommandController opened, OpenCommandController(args.controller));
  M23_ASSIGN_OR_RETURN(auto table, OpenTurntable(options, opened.controller.get()));
  if (verb == "home") M23_RETURN_IF_ERROR(table->Home());
  if (verb == "move") {
    if (args.controller.sim) M23_RETURN_IF_ERROR(table->Home());  // a fresh simulator is not homed
    M23_RETURN_IF_ERROR(table->MoveTo(angle).status());
  }
  M23_ASSIGN_OR_RETURN(const StageReport report, opened.controller->GetStageStatus());
  const Json j = TurntableJson(options, report);
  if (args.controller.json)
    PrintJson(DumpJson(j));
  else
    std::cout << DumpJson(j, 2) << "\n";
  return Status::Ok();
}

struct CameraArgs {
  CameraCommand command;
  std::vector<std::string> action;
  std::string rig;
};

Status RunCamera(CameraArgs args) {
  if (args.action.empty())
    return InvalidInput("rig camera: give an action: list, summary, get NAME, set NAME=VALUE, capture, preview");
  args.command.action = args.action[0];
  if (args.action.size() > 1) args.command.argument = args.action[1];
  CameraOptions options;
  if (!args.rig.empty()) {
    M23_ASSIGN_OR_RETURN(auto doc, ConfigDocument::FromFile(args.rig));
    ReadCameraOptions(doc->Root().Section("camera"), &options);
    M23_RETURN_IF_ERROR(doc->Finish());
  }
  return RunCameraCommand(args.command, options, std::cout);
}

struct RenderShotArgs {
  std::string rig;
  std::string rig_dir;
  std::string out;
  bool png = false;
  bool xsync = false;
};

// The virtual camera's render command: one exposure of the virtual rig, drawn from the scene of
// the rig file under the LEDs lit now, into $M23_VCAM_OUT.
Status RunRenderShot(const RenderShotArgs& args) {
  M23_ASSIGN_OR_RETURN(const RigConfig rig, LoadRigConfig(args.rig));
  if (!rig.is_virtual) return InvalidInput("rig render-shot: " + args.rig + " is not a virtual rig ([rig] virtual)");
  std::map<std::string, std::string> env;
  for (char** e = environ; *e; ++e) {
    const std::string entry = *e;
    if (const size_t eq = entry.find('='); eq != std::string::npos && entry.rfind("M23_VCAM_", 0) == 0) {
      env[entry.substr(0, eq)] = entry.substr(eq + 1);
    }
  }
  const std::string out = !args.out.empty() ? args.out : env.count("M23_VCAM_OUT") ? env["M23_VCAM_OUT"] : "";
  if (out.empty()) return InvalidInput("rig render-shot: give --out or set M23_VCAM_OUT");
  M23_ASSIGN_OR_RETURN(virtual_rig::ShotRequest request,
                       virtual_rig::ShotRequestFromEnvironment(env, args.rig_dir, args.xsync));
  request.png = args.png;
  M23_ASSIGN_OR_RETURN(const auto scene, virtual_rig::VirtualScene::Create(*rig.virtual_scene));
  char stem[32];
  std::snprintf(stem, sizeof stem, "%04llu", static_cast<unsigned long long>(request.shot));
  return virtual_rig::WriteShot(*scene, request, out, stem);
}

struct DoctorArgs {
  DoctorOptions options;
  bool json = false;
};

Status RunDoctor(DoctorArgs args) {
  std::error_code error;
  args.options.render_executable = std::filesystem::read_symlink("/proc/self/exe", error);
  const DoctorReport report = RunRigDoctor(args.options);
  if (args.json) {
    PrintJson(DumpJson(report.ToJson()));
  } else {
    std::cout << report.ToText();
  }
  if (report.ok()) return Status::Ok();
  int failed = 0;
  for (const DoctorCheck& c : report.checks) failed += c.ok ? 0 : 1;
  return Failed(fmt::format("rig doctor: {} check(s) failed", failed));
}

}  // namespace

void RegisterRig(CLI::App& app, Runner* run) {
  CLI::App* rig = app.add_subcommand("rig", "The rig's devices: serial ports, the light controller, the camera");
  rig->require_subcommand(1);

  auto ports_json = std::make_shared<bool>(false);
  CLI::App* ports = rig->add_subcommand("ports", "List serial ports with their USB VID/PID and serial number");
  ports->add_flag("--json", *ports_json, "print JSON");
  ports->callback([run, ports_json] { *run = [ports_json] { return RunPorts(*ports_json); }; });

  auto args = std::make_shared<LightsArgs>();
  CLI::App* lights = rig->add_subcommand("lights", "Talk to the light controller: hello, status, on N, off, flash MS");
  lights->add_option("--port", args->options.port, "serial device (default: found by --vid/--pid)");
  lights->add_option("--vid", args->options.usb_vid, "USB vendor id to find the port by");
  lights->add_option("--pid", args->options.usb_pid, "USB product id to find the port by");
  lights->add_flag("--sim", args->sim, "start the simulated controller (the real firmware in simavr) instead");
  lights->add_option("--firmware", args->firmware, "firmware ELF for --sim (default: the one built)");
  lights->add_flag("--json", args->json, "print JSON");
  lights->add_option("action", args->action, "hello | status | on N | off | flash MS")->expected(1, 2);
  lights->callback([run, args] { *run = [args] { return RunLights(*args); }; });

  auto stage = std::make_shared<StageArgs>();
  CLI::App* st = rig->add_subcommand("stage", "The turntable on the light controller: home, move DEG, status");
  st->add_option("--port", stage->controller.options.port, "the controller's serial device");
  st->add_flag("--sim", stage->controller.sim, "start the simulated controller (the real firmware in simavr)");
  st->add_option("--firmware", stage->controller.firmware, "firmware ELF for --sim (default: the one built)");
  st->add_option("--rig", stage->rig, "rig profile whose [stage] (and [lights.controller]) to use");
  st->add_flag("--json", stage->controller.json, "print JSON");
  st->add_option("action", stage->action, "home | move DEG | status")->expected(1, 2);
  st->callback([run, stage] { *run = [stage] { return RunStage(*stage); }; });

  auto camera = std::make_shared<CameraArgs>();
  CLI::App* cam =
      rig->add_subcommand("camera", "The tethered camera: list, summary, get NAME, set NAME=VALUE, capture, preview");
  cam->add_option("action", camera->action, "list | summary | get NAME | set NAME=VALUE | capture | preview")
      ->expected(1, 2);
  cam->add_option("--rig", camera->rig, "rig TOML file whose [camera] table selects and configures the camera");
  cam->add_option("--out", camera->command.out_dir,
                  "capture: directory for the downloaded files; preview: the JPEG file to write");
  cam->add_option("--repeat", camera->command.repeat, "preview: frames to take, each replacing the file")
      ->capture_default_str();
  cam->add_flag("--trigger", camera->command.use_trigger, "capture: trigger, then wait for the file-added event");
  cam->add_flag("--keep", camera->command.keep_on_camera, "capture: keep the files on the camera");
  cam->add_flag("--json", camera->command.json, "print JSON");
  cam->add_flag("--virtual", camera->command.use_virtual, "use the virtual camera (our libgphoto2 camlib)");
  cam->add_option("--virtual-root", camera->command.virtual_root, "the virtual camera's folder")->capture_default_str();
  cam->callback([run, camera] { *run = [camera] { return RunCamera(*camera); }; });

  auto doctor = std::make_shared<DoctorArgs>();
  CLI::App* doc = rig->add_subcommand("doctor", "Check everything a session needs before it starts; say what to fix");
  doc->add_option("--rig", doctor->options.rig_file, "rig profile (TOML)")->required();
  doc->add_option("--out", doctor->options.session_parent, "where the session will be written (free space)")
      ->capture_default_str();
  doc->add_option("--firmware", doctor->options.firmware_elf, "virtual rig: firmware ELF (default: the one built)");
  doc->add_flag("--json", doctor->json, "print JSON");
  doc->callback([run, doctor] { *run = [doctor] { return RunDoctor(*doctor); }; });

  auto shot = std::make_shared<RenderShotArgs>();
  CLI::App* render = rig->add_subcommand(
      "render-shot", "Virtual rig: render one exposure (the virtual camera runs this for each shot)");
  render->add_option("--rig", shot->rig, "virtual rig TOML file")->required();
  render->add_option("--rig-dir", shot->rig_dir, "the rig's state directory (its lights.state)")->required();
  render->add_option("--out", shot->out, "output directory (default: $M23_VCAM_OUT)");
  render->add_flag("--png", shot->png, "also write an 8-bit PNG of the shot, to look at");
  render->add_flag("--xsync", shot->xsync, "close the controller's X-sync contact for the exposure (a flash fires)");
  render->callback([run, shot] { *run = [shot] { return RunRenderShot(*shot); }; });
}

}  // namespace m23::apps
