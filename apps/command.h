// How a `merge23d` subcommand plugs into the executable.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <string>

#include "core/status.h"

namespace m23::apps {

/// Exit statuses of merge23d: 0 success, 1 the work failed (device, algorithm), 2 bad input or
/// usage (a wrong flag, a malformed file, a bad config value).
int ExitCodeFor(const Status& status);

/// Each Register* adds a subcommand to `app` and sets `*run` to the function that runs it
/// when that subcommand is chosen.
using Runner = std::function<Status()>;

void RegisterSimulate(CLI::App& app, Runner* run);
void RegisterEval(CLI::App& app, Runner* run);
void RegisterBench(CLI::App& app, Runner* run);
void RegisterRig(CLI::App& app, Runner* run);
void RegisterMerge(CLI::App& app, Runner* run);
void RegisterPs(CLI::App& app, Runner* run);
void RegisterCapture(CLI::App& app, Runner* run);
void RegisterCalibrate(CLI::App& app, Runner* run);
void RegisterProcess(CLI::App& app, Runner* run);
void RegisterServe(CLI::App& app, Runner* run);

/// Prints a JSON value on stdout (one line), for `--json`.
void PrintJson(const std::string& json_text);

}  // namespace m23::apps
