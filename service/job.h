// A job of the processing service: what was asked (a session, steps, parameters), where it stands
// and how it ended. The HTTP API's job JSON is Job::ToJson(); docs/service.md describes it.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "core/json.h"
#include "core/status.h"

namespace m23 {

/// The life of a job: queued -> running -> succeeded | failed | cancelled. A running job whose
/// service stopped goes back to queued (and runs again, the processor resuming).
enum class JobState { kQueued, kRunning, kSucceeded, kFailed, kCancelled };

/// "queued", "running", "succeeded", "failed", "cancelled".
const char* JobStateName(JobState state);
/// The state of a name JobStateName gives; InvalidInput otherwise.
StatusOr<JobState> ParseJobState(const std::string& name);
/// Whether the job has ended (succeeded, failed or cancelled).
bool IsFinished(JobState state);

/// The last `progress: step <name> <index>/<count>` line of the processor.
struct JobProgress {
  std::string step;  ///< Name of the step under way; empty before the first progress line.
  int index = 0;     ///< 1-based index of that step.
  int count = 0;     ///< Number of steps of the run.

  bool operator==(const JobProgress&) const = default;
};

/// Parses one processor stderr line `progress: step <name> <i>/<n>` (1 <= i <= n); nullopt for
/// any other line.
std::optional<JobProgress> ParseProgressLine(const std::string& line);

/// What a client asks for in `POST /jobs`.
struct JobRequest {
  std::string session;             ///< Session folder relative to ROOT.
  std::vector<std::string> steps;  ///< Steps to run (empty: the processor's default chain).
  Json params = Json::object();    ///< Processor configuration, written to the job's config.toml.
};

/// Parses and checks a `POST /jobs` body: a JSON object with `session` (string), `steps`
/// (optional array of step names: letters, digits, '_' and '-') and `params` (optional object
/// that TOML can represent: no nulls, arrays of one kind). InvalidInput naming the field
/// otherwise (unknown fields too). The session path itself is checked by ResolveSessionDir.
StatusOr<JobRequest> ParseJobRequest(const std::string& body);

/// `params` as a TOML document (objects become tables); InvalidInput naming the field that TOML
/// cannot hold (null, an array mixing tables and values).
StatusOr<std::string> ParamsToToml(const Json& params);

/// A job as the queue stores it.
struct Job {
  int64_t id = 0;                  ///< Unique, increasing with submission.
  std::string session;             ///< As submitted, relative to ROOT (normalised).
  std::string session_dir;         ///< The session folder, canonical absolute path.
  std::vector<std::string> steps;  ///< As submitted (empty: the processor's default).
  Json params = Json::object();    ///< As submitted.
  JobState state = JobState::kQueued;
  bool cancel_requested = false;  ///< DELETE arrived while running; the processor is being stopped.
  int attempts = 0;               ///< How many times a processor was started for it.
  JobProgress progress;           ///< Of the current (or last) attempt.
  std::string run_dir;            ///< The processor's run folder once reported, else empty.
  Json result;                    ///< The processor's final JSON line (null until it printed one).
  std::string message;            ///< Why it failed, was cancelled or re-queued; empty otherwise.
  std::optional<int> exit_code;   ///< The last processor's exit status (absent if killed or never run).
  std::string created_time;       ///< ISO 8601 UTC, when submitted.
  std::string started_time;       ///< When the last attempt started (empty before).
  std::string finished_time;      ///< When it ended (empty before).
  std::string slurm_job_id;       ///< serve --executor slurm: the Slurm job of its latest attempt, else empty.

  /// The API's job object (without the log tail, which the service adds).
  Json ToJson() const;
};

}  // namespace m23
