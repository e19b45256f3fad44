// The persistent job queue of the processing service: one SQLite database (a table `jobs`).
//
// Every change is one SQLite transaction (WAL journal, synchronous=FULL), so a crash or kill -9
// of the service loses no submitted job and no finished state. The store holds no process state:
// ProcessingService decides what runs; the store records it.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "core/status.h"
#include "service/job.h"

namespace m23 {

/// Jobs in SQLite. Thread-safe: calls are serialised on one connection.
class JobStore {
 public:
  /// Opens (creating when missing) the database at `path` and its schema. IoError naming the
  /// file when SQLite cannot; InvalidInput for a database of another schema version.
  static StatusOr<std::unique_ptr<JobStore>> Open(const std::filesystem::path& path);
  ~JobStore();
  JobStore(const JobStore&) = delete;
  JobStore& operator=(const JobStore&) = delete;

  /// Adds a queued job (id, created_time filled in) and returns it.
  StatusOr<Job> Insert(const JobRequest& request, const std::string& session_dir);

  /// The job `id`; NotFound ("no job 12") when there is none.
  StatusOr<Job> Get(int64_t id);

  /// All jobs, newest first.
  StatusOr<std::vector<Job>> List();

  /// Takes the oldest queued job whose session_dir is not in `busy_session_dirs`: marks it
  /// running, counts the attempt, clears its progress. nullopt when none is eligible.
  StatusOr<std::optional<Job>> ClaimNext(const std::set<std::string>& busy_session_dirs);

  /// Records the processor's latest progress line.
  Status SetProgress(int64_t id, const JobProgress& progress);

  /// Records the run folder the processor reported.
  Status SetRunDir(int64_t id, const std::string& run_dir);

  /// Records the Slurm job of the current attempt (serve --executor slurm); "" clears it.
  Status SetSlurmJob(int64_t id, const std::string& slurm_job_id);

  /// Ends an attempt: `state` is succeeded, failed or cancelled (finished), or queued (the
  /// attempt was interrupted by the service stopping; the job runs again).
  Status Finish(int64_t id, JobState state, const std::string& message, std::optional<int> exit_code,
                const Json& result);

  /// DELETE /jobs/{id}: a queued job becomes cancelled at once; a running one is marked
  /// cancel_requested (the caller stops its processor); a finished job is left as it is.
  /// Returns the job after the change; NotFound for an unknown id.
  StatusOr<Job> RequestCancel(int64_t id);

  /// At start-up: jobs left running by a service that died are queued again (or cancelled when a
  /// cancel was requested). A job with a Slurm job is queued again whatever was requested, its
  /// Slurm job id and cancel request kept: the next attempt re-attaches to that Slurm job (and
  /// cancels it when asked) instead of submitting another. Returns how many were re-queued.
  StatusOr<int> RecoverInterrupted();

 private:
  struct Impl;
  explicit JobStore(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace m23
