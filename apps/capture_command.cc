// merge23d capture: one command from a rig profile to a complete session on disk.
#include <unistd.h>

#include <iostream>

#include "apps/command.h"
#include "capture/capture_job.h"
#include "core/json.h"

namespace m23::apps {
namespace {

struct CaptureArgs {
  CaptureJobOptions job;
  std::string resume;
  bool json = false;
};

// This executable, for the virtual camera's render command.
std::filesystem::path SelfExecutable() {
  std::error_code error;
  const auto self = std::filesystem::read_symlink("/proc/self/exe", error);
  return error ? std::filesystem::path() : self;
}

Status RunCapture(CaptureArgs args) {
  if (!args.resume.empty()) {
    if (!args.job.session_dir.empty()) return InvalidInput("capture: give either --out or --resume, not both");
    args.job.session_dir = args.resume;
    args.job.resume = true;
  }
  args.job.render_executable = SelfExecutable();
  const CaptureSessionResult result = RunCaptureJob(args.job);
  if (args.json) {
    PrintJson(DumpJson(Json{{"outcome", CaptureOutcomeName(result.outcome)},
                            {"message", result.message},
                            {"session", result.session_dir.string()},
                            {"frames_total", result.frames_total},
                            {"frames_captured", result.frames_captured},
                            {"frames_skipped", result.frames_skipped},
                            {"device_retries", result.device_retries},
                            {"frame_retries", result.frame_retries},
                            {"mean_frame_ms",
                             {{"light", result.mean_timings.light_ms},
                              {"capture", result.mean_timings.capture_ms},
                              {"download", result.mean_timings.download_ms},
                              {"check", result.mean_timings.check_ms},
                              {"store", result.mean_timings.store_ms},
                              {"total", result.mean_timings.total_ms}}},
                            {"total_s", result.total_s}}));
  } else {
    std::cerr << result.BriefReport() << "\n";
  }
  if (result.outcome == CaptureOutcome::kInterrupted) {
    return Cancelled("capture interrupted; continue it with: merge23d capture --resume " + result.session_dir.string());
  }
  return result.status;
}

}  // namespace

void RegisterCapture(CLI::App& app, Runner* run) {
  auto args = std::make_shared<CaptureArgs>();
  CLI::App* cmd = app.add_subcommand(
      "capture", "Capture a session: for each view an ambient frame, then one frame per light (crash-safe, resumable)");
  cmd->add_option("--rig", args->job.rig_file, "rig profile (TOML), e.g. config/virtual-rig.toml");
  cmd->add_option("--out", args->job.session_dir, "the new session's folder");
  cmd->add_option("--resume", args->resume, "continue the session in this folder where it stopped");
  cmd->add_option("--firmware", args->job.firmware_elf, "virtual rig: firmware ELF (default: the one built)");
  cmd->add_option("--sim-speed", args->job.sim_speed, "virtual rig: simulated seconds per second, 0.1 to 4")
      ->capture_default_str();
  cmd->add_flag("--json", args->json, "print a JSON summary on stdout");
  cmd->callback([run, args] { *run = [args] { return RunCapture(*args); }; });
}

}  // namespace m23::apps
