// The processor of a job as a child process (docs/service.md, "The processor contract"):
//
//   <processor> process <SESSION> [--steps a,b,c] [--config <job config>] --json
//
// in a process group of its own (cancelling signals the whole group), stdin from /dev/null,
// stderr appended to the job's log file, stdout read by the service for the final JSON line.
// The child gets SIGTERM if the thread that started it dies (PR_SET_PDEATHSIG), so a service
// killed with -9 leaves no processor running that its successor would duplicate.
#pragma once

#include <sys/types.h>

#include <chrono>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/json.h"
#include "core/status.h"

namespace m23 {

/// What to run for one attempt of a job.
struct ProcessorCommand {
  std::filesystem::path processor;    ///< The executable (merge23d itself by default).
  std::filesystem::path session_dir;  ///< Absolute session folder.
  std::vector<std::string> steps;     ///< --steps, joined by commas; none when empty.
  std::filesystem::path config_file;  ///< --config; none when empty.
  std::filesystem::path log_file;     ///< stderr is appended here.

  /// The argument vector, processor first.
  std::vector<std::string> Argv() const;
};

/// How a processor run ended.
struct ProcessorOutcome {
  std::optional<int> exit_code;  ///< Its exit status, when it exited.
  int signal = 0;                ///< The signal that killed it, else 0.
  Json result;                   ///< The last stdout line that parsed as a JSON object; null if none.

  /// Exit status 0 and `"status": "ok"` in the result.
  bool succeeded() const;
  /// "exited with status 1", "killed by signal 9 (Killed)", and the result's message if any.
  std::string Describe() const;
};

/// A running processor. Destroying one whose child still runs kills its process group and reaps it.
class ProcessorRun {
 public:
  /// Forks and execs the command. IoError when the log file or the pipe cannot be opened or
  /// fork fails; an exec failure shows as exit status 127 with the reason in the log.
  static StatusOr<std::unique_ptr<ProcessorRun>> Start(const ProcessorCommand& command);
  ~ProcessorRun();
  ProcessorRun(const ProcessorRun&) = delete;
  ProcessorRun& operator=(const ProcessorRun&) = delete;

  /// Waits up to `timeout` for output or exit; calls `on_log_line` for each new complete line of
  /// the log file. True once the child has exited (then outcome() is valid); any processes it
  /// left in its group are killed then.
  bool Poll(std::chrono::milliseconds timeout, const std::function<void(const std::string&)>& on_log_line);

  /// Sends `signal` (SIGTERM, SIGKILL) to the child's process group.
  void SignalGroup(int signal);

  pid_t pid() const { return pid_; }
  const ProcessorOutcome& outcome() const { return outcome_; }

 private:
  ProcessorRun() = default;
  void ReadStdout();
  void ReadLog(const std::function<void(const std::string&)>& on_log_line);

  pid_t pid_ = -1;
  bool exited_ = false;
  int stdout_fd_ = -1;
  int log_fd_ = -1;  // read side of the log, from where the attempt started
  std::string stdout_buffer_;
  std::string log_buffer_;
  ProcessorOutcome outcome_;
};

/// The last `max_lines` lines of a log file (reading at most its last 64 KiB); empty if absent.
std::vector<std::string> ReadLogTail(const std::filesystem::path& path, int max_lines);

}  // namespace m23
