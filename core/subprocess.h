// Running a short external command to completion (a scheduler's client, say) and reading what it
// printed: posix_spawnp (safe in a threaded program), stdout and stderr each captured, and a
// deadline after which the command is killed. For long-running children with logs and process
// groups, see the service's processor (service/internal/processor.h).
#pragma once

#include <chrono>
#include <string>
#include <vector>

#include "core/status.h"

namespace m23 {

/// What a finished command printed and how it ended.
struct CommandOutput {
  int exit_code = 0;  ///< Its exit status; 128 + N when signal N ended it.
  std::string out;    ///< Its stdout.
  std::string err;    ///< Its stderr.
};

/// Runs `argv` (argv[0] looked up on PATH) with stdin from /dev/null and waits for it.
/// NotFound when argv[0] is not on PATH (naming it); Timeout, naming the command, when it has not
/// ended after `timeout` (it is then killed with SIGKILL and reaped); IoError when it cannot be
/// started. A non-zero exit is not an error here: the caller reads `exit_code`.
StatusOr<CommandOutput> RunCommand(const std::vector<std::string>& argv, std::chrono::milliseconds timeout);

/// `argv` as one line a shell would read back the same: each word single-quoted when it needs it.
std::string ShellQuote(const std::vector<std::string>& argv);
/// One word for a POSIX shell: unchanged when it holds only safe characters, else in single quotes.
std::string ShellQuote(const std::string& word);

}  // namespace m23
