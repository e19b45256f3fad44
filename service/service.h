// `merge23d serve`: the processing service. An HTTP API (cpp-httplib) over a persistent job
// queue (SQLite, service/job_store.h) and a bounded worker pool that runs the processor on
// sessions under a root folder (service/scheduler.h). docs/service.md documents the API, the
// queue's behaviour across restarts, the security rules and the processor contract.
#pragma once

#include <cstddef>
#include <filesystem>
#include <memory>
#include <string>

#include "cluster/slurm.h"
#include "core/status.h"

namespace m23 {

/// A listening address, "host:port" or "[v6]:port".
struct ListenAddress {
  std::string host;  ///< "127.0.0.1", "::1", "localhost", "0.0.0.0", ...
  int port = 0;      ///< 0: the operating system chooses.
};

/// Parses "127.0.0.1:8080", "[::1]:8080", "localhost:0"; InvalidInput naming `field` otherwise.
StatusOr<ListenAddress> ParseListenAddress(const std::string& text, const std::string& field = "listen");

/// Whether `host` is a loopback address (127.0.0.0/8, ::1) or "localhost".
bool IsLoopbackHost(const std::string& host);

/// Everything the service is told.
struct ServiceOptions {
  std::filesystem::path root;             ///< Folder of the sessions (required; must exist).
  std::string listen = "127.0.0.1:8080";  ///< Where to listen; port 0 lets the OS choose.
  int workers = 1;                        ///< Jobs run at once, 1 to 64.
  /// Bearer token every request must carry; empty: none. Required for a non-loopback `listen`.
  /// Never from the command line: `--token-file` or $M23_SERVE_TOKEN.
  std::string token;
  std::filesystem::path processor;    ///< Processor executable; empty: this executable (/proc/self/exe).
  std::filesystem::path db_path;      ///< Job database; empty: ROOT/.merge23d-serve.sqlite.
  std::filesystem::path jobs_dir;     ///< Per-job files (config, log); empty: ROOT/.merge23d-serve-jobs.
  size_t max_body_bytes = 64 * 1024;  ///< Larger request bodies get 413, bytes (> 0).
  int cancel_grace_ms = 5000;         ///< SIGTERM to SIGKILL when stopping a processor, ms (>= 0).
  int poll_interval_ms = 50;          ///< How often workers look at their processors, ms (1 to 1000).
  int log_tail_lines = 20;            ///< Lines of the log in GET /jobs/{id} (0 to 1000).
  /// Most threads answering requests, one per open connection (1 to 1024): a few start, more
  /// as connections arrive, so slow clients hold only their own threads while others are served.
  int http_threads = 128;
  /// Where jobs run: "local" (processor child processes, `workers` at once) or "slurm" (each
  /// attempt an sbatch job, `workers` followed at once; docs/scale-out.md).
  std::string executor = "local";
  SlurmOptions slurm;        ///< executor slurm: what each job asks of Slurm (its `command` replaces `processor`).
  int slurm_poll_ms = 1000;  ///< executor slurm: how often a job's state is asked for, ms (100 to 60000).

  /// The first bad field, named: "workers: expected 1 to 64, got 0", "token: required ...".
  Status Check() const;
};

/// A running service. Destroying it stops it (Stop()).
class ProcessingService {
 public:
  /// Checks the options, opens the job database (refusing one another service holds: Busy),
  /// queues again the jobs a previous service left running, starts the workers and listens.
  static StatusOr<std::unique_ptr<ProcessingService>> Start(ServiceOptions options);
  ~ProcessingService();
  ProcessingService(const ProcessingService&) = delete;
  ProcessingService& operator=(const ProcessingService&) = delete;

  /// The port it listens on (the OS's choice when asked for 0).
  int port() const;
  /// "http://127.0.0.1:8080/".
  std::string url() const;
  /// Stops listening, stops running processors (their jobs are queued again) and joins every
  /// thread. Idempotent.
  void Stop();

 private:
  struct Impl;
  explicit ProcessingService(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace m23
