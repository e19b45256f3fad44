// The lab's daily job: one command from a rig profile to a complete session on disk
// (`merge23d capture`). Opens the rig's devices (or starts the virtual rig), maps the profile onto
// a CapturePlan, runs the sequencer, and on the virtual rig writes the scene's truth beside the
// frames (SESSION/truth/).
#pragma once

#include <filesystem>
#include <iosfwd>
#include <string>

#include "capture/rig_config.h"
#include "capture/session/sequencer.h"

namespace m23 {

struct CaptureJobOptions {
  /// The rig profile. Empty on resume: the session's own rig.toml is used.
  std::filesystem::path rig_file;
  /// The session folder: created (it must not hold a session yet), or resumed with `resume`.
  std::filesystem::path session_dir;
  bool resume = false;  ///< Continue the session in session_dir where it stopped.
  /// The executable the virtual camera runs for each shot (`rig render-shot`); normally
  /// merge23d itself (/proc/self/exe).
  std::filesystem::path render_executable;
  std::string firmware_elf;     ///< Virtual rig: the firmware ELF (empty: the one built).
  double sim_speed = 1.0;       ///< Virtual rig: simulated seconds per second of the firmware.
  std::istream* in = nullptr;   ///< Operator input (prompts); null: std::cin.
  std::ostream* out = nullptr;  ///< Operator prompts; null: std::cout.
  /// Set from outside (or by SIGINT/SIGTERM when install_signals) to stop between exposures.
  std::atomic<bool>* stop = nullptr;
  bool install_signals = true;

  Status Check() const;
};

/// Maps a rig profile onto what the sequencer runs.
CapturePlan MakeCapturePlan(const RigConfig& rig);

/// Runs the capture. The result says what happened; the session on disk says the same.
CaptureSessionResult RunCaptureJob(const CaptureJobOptions& options);

}  // namespace m23
