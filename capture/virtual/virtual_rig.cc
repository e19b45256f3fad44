#include "capture/virtual/virtual_rig.h"

#include <fmt/format.h>

#include "capture/virtual/shot.h"
#include "core/file_util.h"

#ifdef M23_HAVE_LIGHT_SIM
#include "firmware/sim/light_sim.h"
#endif

namespace m23::virtual_rig {

namespace fs = std::filesystem;

namespace {

// Single-quotes a path for /bin/sh.
std::string ShellQuote(const std::string& s) {
  std::string out = "'";
  for (char c : s) {
    if (c == '\'')
      out += "'\\''";
    else
      out += c;
  }
  return out + "'";
}

}  // namespace

Status CheckSimSpeed(double sim_speed, const std::string& owner) {
  if (sim_speed >= kMinSimSpeed && sim_speed <= kMaxSimSpeed) return Status::Ok();
  return InvalidInput(fmt::format("{}: sim_speed: expected simulated seconds per second in [{}, {}], got {}", owner,
                                  kMinSimSpeed, kMaxSimSpeed, sim_speed));
}

Status VirtualRigOptions::Check() const {
  if (dir.empty()) return InvalidInput("virtual rig: dir: expected a working directory");
  if (rig_file.empty() || !fs::is_regular_file(rig_file)) {
    return InvalidInput("virtual rig: rig_file: '" + rig_file.string() + "' is not a file");
  }
  if (render_executable.empty() || !fs::is_regular_file(render_executable)) {
    return InvalidInput("virtual rig: render_executable: '" + render_executable.string() + "' is not a file");
  }
  M23_RETURN_IF_ERROR(CheckSimSpeed(sim_speed, "virtual rig"));
  if (capture_ms < 0) return InvalidInput("virtual rig: capture_ms: expected >= 0");
  if (turntable_steps_per_rev < 8) return InvalidInput("virtual rig: turntable_steps_per_rev: expected >= 8");
  return Status::Ok();
}

struct VirtualRig::Impl {
#ifdef M23_HAVE_LIGHT_SIM
  std::unique_ptr<firmware::LightSim> sim;
#endif
};

VirtualRig::~VirtualRig() {
#ifdef M23_HAVE_LIGHT_SIM
  if (impl_ && impl_->sim) impl_->sim->Stop();
#endif
}

StatusOr<std::unique_ptr<VirtualRig>> VirtualRig::Start(const VirtualRigOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
#ifndef M23_HAVE_LIGHT_SIM
  return InvalidInput(
      "virtual rig: this build has no firmware simulator (install simavr and gcc-avr: scripts/install-deps)");
#else
  std::unique_ptr<VirtualRig> rig(new VirtualRig);
  rig->options_ = options;
  rig->options_.dir = fs::absolute(options.dir).lexically_normal();
  rig->impl_ = std::make_unique<Impl>();
  const fs::path dir = rig->options_.dir;
  M23_RETURN_IF_ERROR(EnsureDirectory(dir));
  M23_RETURN_IF_ERROR(EnsureDirectory(rig->camera_root() / "queue"));

  // The camera: each exposure runs `render-shot`, which reads the state files at that moment.
  const std::string command = "exec " + ShellQuote(fs::absolute(options.render_executable).string()) +
                              " rig render-shot --rig " + ShellQuote(fs::absolute(options.rig_file).string()) +
                              " --rig-dir " + ShellQuote(dir.string()) + (options.xsync_wired ? " --xsync" : "") + "\n";
  M23_RETURN_IF_ERROR(WriteFileAtomic(rig->camera_root() / "render_command", command));
  M23_RETURN_IF_ERROR(WriteFileAtomic(rig->camera_root() / "camera.conf",
                                      "vendor canon\ncapture_ms " + std::to_string(options.capture_ms) + "\n"));

  firmware::LightSimOptions sim_options;
  sim_options.firmware_elf = options.firmware_elf.empty() ? M23_FIRMWARE_ELF : options.firmware_elf;
  sim_options.speed = options.sim_speed;
  sim_options.status_file = (dir / "lights.state").string();
  sim_options.status_socket = (dir / kSimSocketName).string();
  sim_options.stage_steps_per_rev = options.turntable_steps_per_rev;
  sim_options.stage_start_steps = options.turntable_start_steps;
  if (const std::string error = sim_options.Check(); !error.empty()) return InvalidInput("virtual rig: " + error);
  std::string error;
  rig->impl_->sim = firmware::LightSim::Create(sim_options, &error);
  if (!rig->impl_->sim) return InvalidInput("virtual rig: cannot start the firmware simulator: " + error);
  rig->impl_->sim->Start();
  rig->light_port_ = rig->impl_->sim->pty_name();
  // The status file appears with the first state change; write the dark state until then.
  if (!fs::exists(dir / "lights.state")) {
    M23_RETURN_IF_ERROR(WriteFileAtomic(dir / "lights.state", rig->impl_->sim->StateLine() + "\n"));
  }
  return rig;
#endif
}

CameraOptions VirtualRig::camera_options(const CameraOptions& base) const {
  CameraOptions options = base;
  const std::string port = "disk:" + camera_root().string();
  options.driver = "gphoto2";
  options.model = "merge23d Virtual DSLR";
  options.port = port;
  if (options.camlibs_dir.empty()) options.camlibs_dir = VirtualCamlibsDir();
  options.extra_ports = {port};
  return options;
}

int64_t VirtualRig::TurntableSteps() const {
#ifdef M23_HAVE_LIGHT_SIM
  return impl_->sim ? impl_->sim->StageSteps() : 0;
#else
  return 0;
#endif
}

std::string VirtualRig::StateLine() const {
#ifdef M23_HAVE_LIGHT_SIM
  return impl_->sim ? impl_->sim->StateLine() : "";
#else
  return "";
#endif
}

}  // namespace m23::virtual_rig
