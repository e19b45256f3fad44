// Named spdlog loggers, one per module, sharing one sink and one level.
//
// info: milestones; debug: per-frame and per-iteration detail; trace: serial hex dumps.
// Log an error once, where it is handled.
#pragma once

#include <spdlog/spdlog.h>

#include <memory>
#include <string>

#include "core/status.h"

namespace m23 {

/// The logger of a module ("core", "drivers", "reconstruct", ...), created on first use.
/// All loggers write to stderr so stdout stays clean for `--json` outputs.
std::shared_ptr<spdlog::logger> GetLogger(const std::string& module);

/// Sets the level of every logger, present and future: trace, debug, info, warn, error, off.
Status SetLogLevel(const std::string& level);

/// Also writes every logger's output to `path` (appended), e.g. a processing run's log.
Status AddLogFile(const std::string& path);

}  // namespace m23
