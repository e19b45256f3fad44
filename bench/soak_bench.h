// Faulted soak of the capture path: the real light-controller firmware in simavr (its serial line
// noisy, the controller reset now and then) and a fake camera whose frames show the LED the
// firmware has lit, with injected busy, timeout, disconnect and corrupt-download faults, through
// the real driver and sequencer into a session on disk. It counts the frames lost, duplicated or
// showing the wrong light (each should be 0), and the retries and resumes it took.
#pragma once

#include <filesystem>
#include <string>

#include "core/json.h"
#include "core/status.h"

namespace m23::bench {

struct SoakBenchOptions {
  int views = 40;   ///< Views (>= 1); exposures are about views x (lights + 1).
  int lights = 24;  ///< LEDs per view (1 to 32).
  /// Per exposure, the probability of each injected fault (each in [0, 0.5]).
  double busy = 0.02, timeout = 0.02, corrupt = 0.01, disconnect = 0.002, controller_reset = 0.005;
  /// Serial noise, per byte, both directions: a flipped bit, a lost byte (each in [0, 0.01]).
  double line_flip = 0.0005, line_drop = 0.0005;
  uint64_t seed = 1;
  int max_resumes = 100;       ///< Resumes after a permanent fault before the soak gives up.
  std::filesystem::path work;  ///< Session folder's parent; empty: a temporary folder, removed.
  std::string firmware_elf;    ///< Empty: the one this build made.

  Status Check() const;
};

/// Runs the soak; the JSON has exposures, frames, lost, duplicated, wrong_light, retries,
/// resumes, faults injected by kind, seconds and frames per second.
StatusOr<Json> RunSoakBench(const SoakBenchOptions& options);

}  // namespace m23::bench
