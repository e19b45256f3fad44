// `merge23d rig doctor`: checks everything a session needs before it starts, and says what to do
// about each problem: the camera (detected, not claimed by another process, battery and card,
// every configured setting accepted), the light controller (port present and accessible, hello
// and firmware version, every configured channel lights) and the disk (room for the session).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "core/json.h"

namespace m23 {

/// One check's result.
struct DoctorCheck {
  std::string name;      ///< e.g. "camera detected".
  bool ok = false;       ///< Passed (or not applicable, see `skipped`).
  bool skipped = false;  ///< Not applicable here (e.g. battery level not reported); counts as ok.
  std::string detail;    ///< What was found.
  std::string advice;    ///< What to do when it failed.
};

/// All checks, in the order they ran.
struct DoctorReport {
  std::vector<DoctorCheck> checks;
  /// True when no check failed.
  bool ok() const;
  /// One line per check: "ok", "FAIL" or "n/a", name, detail, and the advice under a failure.
  std::string ToText() const;
  Json ToJson() const;
};

struct DoctorOptions {
  std::filesystem::path rig_file;              ///< The rig profile.
  std::filesystem::path session_parent = ".";  ///< Where the session will be written (free space).
  std::filesystem::path render_executable;     ///< Virtual rig: the render command's executable.
  std::string firmware_elf;                    ///< Virtual rig: firmware ELF (empty: the one built).
};

/// Runs every check it can; a failure does not stop the others unless they depend on it.
DoctorReport RunRigDoctor(const DoctorOptions& options);

/// Processes (pid and name) that hold `device` (e.g. /dev/bus/usb/001/007) open, from /proc.
std::vector<std::string> ProcessesHolding(const std::filesystem::path& device);

}  // namespace m23
