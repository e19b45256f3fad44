// Slurm, as batch work sees it: the sbatch options a lab sets (a table: flags and help from one
// place), the state of a job's tasks, and a client that submits, queries and cancels. The real
// client runs Slurm's own commands (sbatch, scontrol, scancel on PATH; SLURM_CONF picks the
// cluster as it does for them), so nothing here needs slurmrestd or accounting (docs/scale-out.md).
#pragma once

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "core/options.h"
#include "core/status.h"

namespace m23 {

/// What every task of a submission asks of Slurm. `process --all --slurm` and `serve --executor
/// slurm` take the same flags (--slurm-partition, ...).
struct SlurmOptions {
  std::string partition;                ///< -p; empty: the cluster's default partition.
  std::string time_limit;               ///< --time, in Slurm's forms ("90", "1:30:00", "2-0"); empty: the partition's.
  int cpus_per_task = 2;                ///< --cpus-per-task.
  std::string memory;                   ///< --mem per task ("8G", "16000M"); empty: the cluster's default.
  int max_running = 0;                  ///< An array's tasks running at once (sbatch --array=...%N); 0: no limit.
  std::vector<std::string> extra_args;  ///< Further sbatch arguments, one word each ("--qos=low").
  std::string command;                  ///< merge23d as the nodes run it (absolute); empty: this executable.
  int command_timeout_ms = 30000;       ///< Each sbatch, scontrol or scancel call, ms.

  template <typename Self, typename Visit>
  static void Fields(Self& self, Visit&& visit) {
    visit("partition", self.partition, Opt().Flag("--slurm-partition").Help("partition (empty: the default)"));
    visit("time_limit", self.time_limit,
          Opt().Flag("--slurm-time").Help("time limit per task, as sbatch --time takes it (empty: the partition's)"));
    visit("cpus_per_task", self.cpus_per_task, Opt().In(1, 1024).Flag("--slurm-cpus").Help("cpus per task"));
    visit("memory", self.memory, Opt().Flag("--slurm-mem").Help("memory per task, as sbatch --mem takes it (8G)"));
    visit("max_running", self.max_running,
          Opt().In(0, 100000).Flag("--slurm-max-tasks").Help("tasks of the array running at once (0: no limit)"));
    visit("extra_args", self.extra_args, Opt().Flag("--slurm-arg").Help("another sbatch argument (repeatable)"));
    visit("command", self.command,
          Opt().Flag("--slurm-command").Help("merge23d on the nodes, absolute (empty: this executable)"));
    visit("command_timeout_ms", self.command_timeout_ms,
          Opt().In(100, 600000).Help("each sbatch, scontrol or scancel call, ms"));
  }
  /// The table's bounds, then the forms of time_limit and memory and an absolute command;
  /// InvalidInput "slurm.memory: ..." naming the field.
  Status Check() const;
  /// The sbatch arguments these give (not --array, --output or the script).
  std::vector<std::string> SbatchArgs() const;
  /// `command`, or this executable's absolute path when empty.
  StatusOr<std::string> Command() const;
};

/// One task of a job (an array's task, or a job that is no array) as Slurm reports it.
struct SlurmTask {
  std::string job_id;     ///< Its own JobId (an array's pending tasks share the array's).
  int array_index = -1;   ///< ArrayTaskId; -1 for a job that is no array.
  std::string state;      ///< JobState: PENDING, RUNNING, COMPLETED, FAILED, CANCELLED, TIMEOUT, ...
  std::string reason;     ///< Why it waits or ended ("None", "JobArrayTaskLimit", ...).
  std::string exit_code;  ///< "status:signal", e.g. "0:0", "1:0", "0:15".

  /// Queued, running or on its way out: its outcome is not known yet.
  bool active() const;
};

/// The records of `scontrol show job -o` (one line each). An array's pending tasks come as one
/// record ("ArrayTaskId=2-4%2"): each index becomes a task. InvalidInput naming the line for a
/// record without JobId or JobState.
StatusOr<std::vector<SlurmTask>> ParseScontrolJobs(const std::string& text);

/// Submits, follows and cancels jobs. The real one runs Slurm's commands; tests may fake it.
class SlurmClient {
 public:
  virtual ~SlurmClient() = default;
  /// `sbatch args... script`; the job id. Failed with sbatch's own message when it refuses.
  virtual StatusOr<std::string> Submit(const std::vector<std::string>& args, const std::filesystem::path& script) = 0;
  /// Every task of job `id`; empty when Slurm no longer knows it (ended longer ago than the
  /// cluster's MinJobAge, 300 s by default).
  virtual StatusOr<std::vector<SlurmTask>> Tasks(const std::string& id) = 0;
  /// `scancel id`: every task of the job, queued or running.
  virtual Status Cancel(const std::string& id) = 0;
};

/// The client that runs sbatch, scontrol and scancel, each within `timeout_ms`. NotFound, saying
/// this is no Slurm submit host, when the commands are not on PATH.
std::unique_ptr<SlurmClient> MakeSlurmCommands(int timeout_ms);

}  // namespace m23
