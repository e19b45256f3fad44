#include "service/internal/scheduler.h"

#include <signal.h>

#include "core/file_util.h"
#include "core/logging.h"
#include "core/time.h"
#include "service/internal/paths.h"
#include "service/internal/processor.h"
#include "service/internal/slurm_run.h"

namespace m23 {
namespace fs = std::filesystem;
namespace {

using Clock = std::chrono::steady_clock;

// The run folder the processor reported, canonical, if it lies inside the session folder.
StatusOr<std::string> ReportedRunDir(const Json& result, const std::string& session_dir) {
  if (!result.is_object() || !result.contains("run_dir") || !result["run_dir"].is_string()) {
    return InvalidInput("the processor reported no run_dir");
  }
  const std::string reported = result["run_dir"].get<std::string>();
  std::error_code ec;
  const fs::path run_dir = fs::canonical(reported, ec);
  if (ec || !IsWithin(run_dir, session_dir)) {
    return InvalidInput("the processor's run_dir " + reported + " is not a folder inside the session");
  }
  return run_dir.string();
}

}  // namespace

fs::path JobFilesDir(const fs::path& jobs_dir, int64_t id) {
  return jobs_dir / std::to_string(id);
}

Scheduler::Scheduler(JobStore* store, SchedulerOptions options) : store_(store), options_(std::move(options)) {
  for (int i = 0; i < options_.workers; ++i) workers_.emplace_back([this] { WorkerLoop(); });
}

Scheduler::~Scheduler() {
  Stop();
}

void Scheduler::Notify() {
  wake_.notify_all();
}

void Scheduler::Cancel(int64_t id) {
  std::lock_guard lock(mutex_);
  cancel_ids_.insert(id);
}

void Scheduler::Stop() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
    stop_requested_ = true;
  }
  wake_.notify_all();
  for (std::thread& worker : workers_) {
    if (worker.joinable()) worker.join();
  }
  workers_.clear();
}

void Scheduler::WorkerLoop() {
  std::unique_lock lock(mutex_);
  while (!stopping_) {
    StatusOr<std::optional<Job>> claimed = store_->ClaimNext(busy_sessions_);
    if (!claimed.ok()) {
      GetLogger("service")->error("cannot take a job from the queue: {}", claimed.status().ToString());
      wake_.wait_for(lock, std::chrono::seconds(1));
      continue;
    }
    if (!claimed->has_value()) {
      // Woken by Notify() or a finished job; the timeout is only a safety net.
      wake_.wait_for(lock, std::chrono::seconds(1));
      continue;
    }
    const Job job = std::move(**claimed);
    busy_sessions_.insert(job.session_dir);
    lock.unlock();
    RunJob(job);
    lock.lock();
    busy_sessions_.erase(job.session_dir);
    cancel_ids_.erase(job.id);
    wake_.notify_all();  // a job of the same session may wait
  }
}

void Scheduler::Fail(const Job& job, const Status& status) {
  auto log = GetLogger("service");
  log->error("job {} ({}): {}", job.id, job.session, status.ToString());
  const Status recorded = store_->Finish(job.id, JobState::kFailed, status.message(), std::nullopt, Json());
  if (!recorded.ok()) log->error("job {}: {}", job.id, recorded.ToString());
}

bool Scheduler::CancelWanted(int64_t id) {
  std::lock_guard lock(mutex_);
  return cancel_ids_.contains(id);
}

void Scheduler::RunJob(const Job& job) {
  const fs::path dir = JobFilesDir(options_.jobs_dir, job.id);
  ProcessorCommand command{options_.processor, job.session_dir, job.steps, {}, dir / "log.txt"};
  if (const Status made = EnsureDirectory(dir); !made.ok()) return Fail(job, made);
  if (!job.params.empty()) {
    StatusOr<std::string> toml = ParamsToToml(job.params);
    if (!toml.ok()) return Fail(job, toml.status());
    command.config_file = dir / "config.toml";
    if (const Status written = WriteFileAtomic(command.config_file, *toml); !written.ok()) return Fail(job, written);
  }
  {  // a header line in the log for each attempt
    std::string header = "[merge23d serve] " + UtcTimestampNow() + " job " + std::to_string(job.id) + " attempt " +
                         std::to_string(job.attempts) + ":";
    for (const std::string& arg : command.Argv()) header += " " + arg;
    FILE* file = std::fopen(command.log_file.c_str(), "a");
    if (file) {
      std::fprintf(file, "%s\n", header.c_str());
      std::fclose(file);
    }
  }
  if (options_.executor == "slurm") return RunOnSlurm(job, command);
  if (!job.slurm_job_id.empty()) {
    // Running it here as well could run it twice.
    return Fail(job, Failed("it was submitted to Slurm as job " + job.slurm_job_id +
                            " by a service with --executor slurm: start the service with --executor slurm to follow "
                            "it"));
  }
  RunLocally(job, command);
}

void Scheduler::RunLocally(const Job& job, const ProcessorCommand& command) {
  auto log = GetLogger("service");
  StatusOr<std::unique_ptr<ProcessorRun>> started = ProcessorRun::Start(command);
  if (!started.ok()) return Fail(job, started.status());
  ProcessorRun& run = **started;
  log->info("job {} ({}): attempt {} started, pid {}", job.id, job.session, job.attempts, run.pid());
  const Clock::time_point start_time = Clock::now();

  std::optional<Clock::time_point> terminated_at;
  bool killed = false, cancelled = false, interrupted = false;
  const auto on_log_line = [&](const std::string& line) {
    if (const std::optional<JobProgress> progress = ParseProgressLine(line)) {
      if (const Status set = store_->SetProgress(job.id, *progress); !set.ok()) log->warn("{}", set.ToString());
    }
  };
  while (!run.Poll(std::chrono::milliseconds(options_.poll_interval_ms), on_log_line)) {
    if (!terminated_at) {
      cancelled = CancelWanted(job.id);
      interrupted = !cancelled && stop_requested_;
      if (cancelled || interrupted) {
        log->info("job {}: stopping the processor ({})", job.id, cancelled ? "cancelled" : "the service stops");
        run.SignalGroup(SIGTERM);
        terminated_at = Clock::now();
      }
    } else if (!killed && Clock::now() - *terminated_at > std::chrono::milliseconds(options_.cancel_grace_ms)) {
      log->warn("job {}: the processor ignored SIGTERM for {} ms; SIGKILL", job.id, options_.cancel_grace_ms);
      run.SignalGroup(SIGKILL);
      killed = true;
    }
  }
  EndAttempt(job, run.outcome(), cancelled, interrupted,
             std::chrono::duration<double>(Clock::now() - start_time).count(), "");
}

void Scheduler::RunOnSlurm(const Job& job, const ProcessorCommand& command) {
  auto log = GetLogger("service");
  std::unique_ptr<SlurmRun> run;
  if (!job.slurm_job_id.empty() && SlurmRun::Traceable(command, job.slurm_job_id, options_.slurm_client)) {
    run = SlurmRun::Attach(command, job.slurm_job_id, options_.slurm_client);
    log->info("job {} ({}): attempt {} follows Slurm job {} (submitted before the service restarted)", job.id,
              job.session, job.attempts, run->id());
  } else {
    if (!job.slurm_job_id.empty()) {
      log->warn("job {}: Slurm no longer knows job {} and it left no result; submitting again", job.id,
                job.slurm_job_id);
    }
    StatusOr<std::unique_ptr<SlurmRun>> submitted = SlurmRun::Submit(
        command, options_.slurm_job_prefix + "-" + std::to_string(job.id), options_.slurm, options_.slurm_client);
    if (!submitted.ok()) return Fail(job, submitted.status());
    run = std::move(*submitted);
    // At once: a service killed from here on finds the Slurm job in the queue and follows it.
    if (const Status set = store_->SetSlurmJob(job.id, run->id()); !set.ok()) log->error("{}", set.ToString());
    log->info("job {} ({}): attempt {} submitted as Slurm job {}", job.id, job.session, job.attempts, run->id());
  }
  const Clock::time_point start_time = Clock::now();
  const auto on_log_line = [&](const std::string& line) {
    if (const std::optional<JobProgress> progress = ParseProgressLine(line)) {
      if (const Status set = store_->SetProgress(job.id, *progress); !set.ok()) log->warn("{}", set.ToString());
    }
  };
  bool cancelled = job.cancel_requested, cancel_sent = false, interrupted = false;
  while (true) {
    cancelled = cancelled || CancelWanted(job.id);
    if (cancelled && !cancel_sent) {
      const Status sent = run->Cancel();  // tried again at the next poll when Slurm does not answer
      if (sent.ok())
        log->info("job {}: cancelled Slurm job {}", job.id, run->id());
      else
        log->warn("job {}: {}", job.id, sent.ToString());
      cancel_sent = sent.ok();
    }
    if (!cancelled && stop_requested_) {
      interrupted = true;  // the Slurm job goes on; the next service follows it
      break;
    }
    if (run->Poll(on_log_line)) break;
    const Clock::time_point next = Clock::now() + std::chrono::milliseconds(options_.slurm_poll_ms);
    while (Clock::now() < next && !stop_requested_ && !(CancelWanted(job.id) && !cancel_sent)) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  }
  EndAttempt(job, run->outcome(), cancelled, interrupted,
             std::chrono::duration<double>(Clock::now() - start_time).count(),
             interrupted ? "Slurm job " + run->id() + " goes on; the next service follows it" : run->how());
}

void Scheduler::EndAttempt(const Job& job, const ProcessorOutcome& outcome, bool cancelled, bool interrupted,
                           double seconds, const std::string& note) {
  auto log = GetLogger("service");
  StatusOr<std::string> run_dir = ReportedRunDir(outcome.result, job.session_dir);
  if (run_dir.ok()) {
    if (const Status set = store_->SetRunDir(job.id, *run_dir); !set.ok()) log->warn("{}", set.ToString());
  }
  const std::string suffix = note.empty() ? "" : "; " + note;
  JobState state = JobState::kFailed;
  std::string message;
  if (cancelled) {
    state = JobState::kCancelled;
    message = "cancelled while running (" + outcome.Describe() + suffix + ")";
  } else if (interrupted) {
    state = JobState::kQueued;
    message = "queued again: the service stopped while it ran" + suffix;
  } else if (!outcome.succeeded()) {
    message = outcome.Describe() + suffix;
  } else if (!run_dir.ok()) {
    message = run_dir.status().message();
  } else {
    state = JobState::kSucceeded;
  }
  log->info("job {} ({}): {} after {:.2f} s{}{}", job.id, job.session, JobStateName(state), seconds,
            message.empty() ? "" : ": ", message);
  if (const Status recorded = store_->Finish(job.id, state, message, outcome.exit_code, outcome.result);
      !recorded.ok()) {
    log->error("job {}: {}", job.id, recorded.ToString());
  }
}

}  // namespace m23
