// Batch runs of `merge23d process` over every session under a folder (`process --all ROOT`): on
// this machine, a few sessions at once, or as one Slurm job array whose tasks each process one
// session that is not up to date (docs/scale-out.md). Both end in the same summary table.
//
// A Slurm batch lives in ROOT/.slurm/<when>-<pid>/, which every node must see:
//   batch.json      job id, run, the sessions in task order, when it was submitted
//   sessions.txt    one absolute session folder per line (task i reads line i + 1)
//   task.sh         the script each task runs: `merge23d process SESSION ... --json`
//   config.toml     a copy of --config, so that tasks started later read the same one
//   task-<i>.log    task i's log (Slurm's --output)
//   result-<i>.json task i's JSON result, renamed into place when `process` has ended
// A requeued or preempted task runs `process` again, which resumes from its committed steps.
#pragma once

#include <atomic>
#include <filesystem>
#include <string>
#include <vector>

#include "cluster/slurm.h"
#include "core/json.h"
#include "core/status.h"
#include "pipeline/process.h"

namespace m23 {

/// What a batch runs: `process` with these options (its `session` set per session) on every
/// session under `root`.
struct BatchOptions {
  std::filesystem::path root;
  ProcessOptions process;
  int jobs = 1;  ///< Local runs: sessions processed at once.
};

/// One session's line of the summary table.
struct BatchRow {
  std::string session;
  std::string status;   ///< "ok", or "failed: <message>".
  std::string metrics;  ///< A few key numbers (KeyMetrics).
  double seconds = 0;

  bool ok() const { return status == "ok"; }
  /// The row of a finished `process` run, from its result or from its JSON (`process --json`).
  static BatchRow FromResult(const std::string& session, const ProcessResult& result);
  static BatchRow FromJson(const std::string& session, const Json& result);
};

/// Every session folder (one holding session.json) under `root`, absolute and sorted; NotFound when none.
StatusOr<std::vector<std::filesystem::path>> FindSessions(const std::filesystem::path& root);

/// One short line of key numbers of a run's metrics (rms and normal ratios, a view's PS error).
std::string KeyMetrics(const Json& metrics);

/// The summary table, and the same as JSON (a list of {session, status, seconds, metrics}).
std::string FormatBatchTable(const std::vector<BatchRow>& rows);
Json BatchTableJson(const std::vector<BatchRow>& rows);
/// Ok, or Failed "process --all: N of M sessions failed".
Status BatchStatus(const std::vector<BatchRow>& rows);

/// Processes every session here, `options.jobs` at once; stops between sessions when `stop` is set.
StatusOr<std::vector<BatchRow>> RunLocalBatch(const BatchOptions& options, const std::atomic<bool>* stop);

/// A submitted Slurm batch.
struct SlurmBatch {
  std::string job_id;
  std::filesystem::path dir;          ///< ROOT/.slurm/<when>-<pid>.
  std::vector<std::string> sessions;  ///< Task i processes sessions[i].
  std::vector<BatchRow> up_to_date;   ///< Sessions not submitted: every step's stamp matched.
};

/// Submits one job array for the sessions under `options.root` that have a step to run (all of
/// them with `force`); a session whose steps are all up to date gets its row from its stamps and
/// no task. When none needs a task, nothing is submitted (job_id empty).
StatusOr<SlurmBatch> SubmitSlurmBatch(const BatchOptions& options, const SlurmOptions& slurm, SlurmClient* client);

/// Where a batch stands.
struct SlurmBatchState {
  std::vector<BatchRow> rows;                 ///< Every session of the batch, submitted or not, in FindSessions order.
  int queued = 0, running = 0, finished = 0;  ///< Of the submitted tasks.
  bool done() const { return queued == 0 && running == 0; }
  /// Each task: index, state ("queued", "running", "ok", "failed: ..."), session.
  std::string Describe(const SlurmBatch& batch) const;
};

/// Reads the tasks' result files and asks Slurm about the others. A task Slurm reports ended (or
/// no longer knows) without a result file is failed with its state and its log's last line.
StatusOr<SlurmBatchState> PollSlurmBatch(const SlurmBatch& batch, SlurmClient* client);

/// The batch of job `job_id`: found through the submitting user's index
/// ($XDG_STATE_HOME/merge23d/slurm/<id>, else ~/.local/state/...), or under `root`'s .slurm/ when
/// given. NotFound saying where it looked.
StatusOr<SlurmBatch> FindSlurmBatch(const std::string& job_id, const std::filesystem::path& root);

}  // namespace m23
