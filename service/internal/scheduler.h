// The worker pool of the processing service: takes queued jobs from the JobStore, runs each as a
// processor child (service/processor.h) or as a Slurm job (service/slurm_run.h), records progress
// and outcome, and stops processors on cancel or shutdown (Slurm jobs are cancelled on cancel only:
// at shutdown they go on, and the next service re-attaches). At most one job per session runs at a time.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <filesystem>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "cluster/slurm.h"
#include "service/internal/job_store.h"
#include "service/internal/processor.h"
#include "service/job.h"

namespace m23 {

/// How the pool runs processors.
struct SchedulerOptions {
  std::filesystem::path processor;  ///< The processor executable (absolute).
  std::filesystem::path jobs_dir;   ///< Per-job files: <jobs_dir>/<id>/config.toml and log.txt.
  int workers = 1;                  ///< Jobs run at once (>= 1).
  int cancel_grace_ms = 5000;       ///< Between SIGTERM and SIGKILL of a processor being stopped, ms.
  int poll_interval_ms = 50;        ///< How often a worker looks at its processor, ms.
  /// Where processors run: "local" (child processes) or "slurm" (each attempt an sbatch job,
  /// followed through `slurm_client`; jobs_dir must be on a filesystem the nodes see).
  std::string executor = "local";
  SlurmOptions slurm;                               ///< executor slurm: what each job asks for.
  SlurmClient* slurm_client = nullptr;              ///< executor slurm; outlives the scheduler.
  int slurm_poll_ms = 1000;                         ///< How often a worker asks Slurm about its job, ms.
  std::string slurm_job_prefix = "merge23d-serve";  ///< Slurm job names: <prefix>-<job id>.
};

/// The folder of a job's own files under `jobs_dir`.
std::filesystem::path JobFilesDir(const std::filesystem::path& jobs_dir, int64_t id);

/// Runs jobs from `store` on `options.workers` threads until Stop().
class Scheduler {
 public:
  /// Starts the workers. `store` must outlive the scheduler.
  Scheduler(JobStore* store, SchedulerOptions options);
  /// Stop().
  ~Scheduler();
  Scheduler(const Scheduler&) = delete;
  Scheduler& operator=(const Scheduler&) = delete;

  /// Wakes idle workers: a job was queued.
  void Notify();
  /// Stops the processor of running job `id` (the store already marked it cancel_requested).
  void Cancel(int64_t id);
  /// Stops every processor (SIGTERM, then SIGKILL after the grace period), queues their jobs
  /// again and joins the workers. Idempotent.
  void Stop();

 private:
  void WorkerLoop();
  void RunJob(const Job& job);
  void RunLocally(const Job& job, const ProcessorCommand& command);
  void RunOnSlurm(const Job& job, const ProcessorCommand& command);
  bool CancelWanted(int64_t id);
  // Records how an attempt ended; `note` (Slurm's word on it) is added to the message.
  void EndAttempt(const Job& job, const ProcessorOutcome& outcome, bool cancelled, bool interrupted, double seconds,
                  const std::string& note);
  void Fail(const Job& job, const Status& status);

  JobStore* store_;
  SchedulerOptions options_;
  std::mutex mutex_;
  std::condition_variable wake_;
  bool stopping_ = false;                    // guarded by mutex_
  std::set<std::string> busy_sessions_;      // session_dir of running jobs, guarded by mutex_
  std::set<int64_t> cancel_ids_;             // running jobs to stop, guarded by mutex_
  std::atomic<bool> stop_requested_{false};  // stopping_, readable without the lock
  std::vector<std::thread> workers_;
};

}  // namespace m23
