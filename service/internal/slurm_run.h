// One attempt of a service job as a Slurm job (serve --executor slurm; docs/scale-out.md): the
// processor command of docs/service.md's contract in a batch script, its stderr appended to the
// job's log on the shared filesystem, its stdout renamed into <jobs_dir>/<id>/result-<slurm id>.json
// when it ends. The service keeps the Slurm job id in the queue, so that a restarted service
// re-attaches to a job still running instead of submitting it again.
#pragma once

#include <chrono>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>

#include "cluster/slurm.h"
#include "service/internal/processor.h"

namespace m23 {

class SlurmRun {
 public:
  /// Submits `command` (its processor, session, steps, config; its log file) as a Slurm job named
  /// `name`, writing the batch script beside the log.
  static StatusOr<std::unique_ptr<SlurmRun>> Submit(const ProcessorCommand& command, const std::string& name,
                                                    const SlurmOptions& options, SlurmClient* client);
  /// Follows Slurm job `id`, submitted earlier for `command` (by this service or its predecessor).
  static std::unique_ptr<SlurmRun> Attach(const ProcessorCommand& command, const std::string& id, SlurmClient* client);
  /// Whether Slurm still knows job `id` or it left its result: false means it ended long ago
  /// without one (or never ran), and the attempt has to be submitted again.
  static bool Traceable(const ProcessorCommand& command, const std::string& id, SlurmClient* client);

  /// Asks Slurm, then looks for the result; calls `on_log_line` for each new line of the log.
  /// True once the job has ended (then outcome() and how() are set). A Slurm that does not answer
  /// is waited out; after `give_up` without an answer the attempt ends failed.
  bool Poll(const std::function<void(const std::string&)>& on_log_line,
            std::chrono::seconds give_up = std::chrono::seconds(300));
  /// scancel: Slurm ends the job's processes; Poll() then sees it ended.
  Status Cancel();

  const std::string& id() const { return id_; }
  const ProcessorOutcome& outcome() const { return outcome_; }
  /// "Slurm job 12 COMPLETED (exit 0:0)", or why it ended without a result.
  const std::string& how() const { return how_; }

 private:
  SlurmRun() = default;
  void ReadLog(const std::function<void(const std::string&)>& on_log_line);

  ProcessorCommand command_;
  std::string id_;
  SlurmClient* client_ = nullptr;
  uintmax_t log_offset_ = 0;
  std::string log_buffer_;
  std::chrono::steady_clock::time_point last_answer_ = std::chrono::steady_clock::now();
  ProcessorOutcome outcome_;
  std::string how_;
};

}  // namespace m23
