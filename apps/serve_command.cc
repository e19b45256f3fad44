// merge23d serve: the processing service (HTTP API, persistent queue, worker pool); docs/service.md.
#include <signal.h>

#include <cstdlib>

#include "apps/command.h"
#include "apps/option_flags.h"
#include "core/file_util.h"
#include "core/logging.h"
#include "service/service.h"

namespace m23::apps {
namespace {

struct ServeArgs {
  ServiceOptions options;
  std::string token_file;
};

// The token from --token-file (its first line, surrounding white space removed) or else
// $M23_SERVE_TOKEN; empty when neither is given. Never from the command line itself.
StatusOr<std::string> ReadToken(const std::string& token_file) {
  std::string token;
  if (!token_file.empty()) {
    M23_ASSIGN_OR_RETURN(token, ReadTextFile(token_file));
    token = token.substr(0, token.find('\n'));
  } else if (const char* env = std::getenv("M23_SERVE_TOKEN")) {
    token = env;
  } else {
    return std::string();
  }
  const size_t begin = token.find_first_not_of(" \t\r");
  const size_t end = token.find_last_not_of(" \t\r");
  token = begin == std::string::npos ? "" : token.substr(begin, end - begin + 1);
  if (token.empty()) {
    return InvalidInput(token_file.empty() ? "$M23_SERVE_TOKEN is empty" : "--token-file: " + token_file + " is empty");
  }
  return token;
}

Status RunServe(ServeArgs args) {
  M23_ASSIGN_OR_RETURN(args.options.token, ReadToken(args.token_file));
  // Block the stop signals before any thread starts, so that every thread inherits the mask and
  // this one takes them with sigwait (processors get a clean mask).
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGINT);
  sigaddset(&stop_signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);
  M23_ASSIGN_OR_RETURN(std::unique_ptr<ProcessingService> service, ProcessingService::Start(args.options));
  int signal = 0;
  sigwait(&stop_signals, &signal);
  GetLogger("service")->info("{}: stopping (running jobs are queued again)", strsignal(signal));
  service->Stop();
  return Status::Ok();
}

}  // namespace

void RegisterServe(CLI::App& app, Runner* run) {
  auto args = std::make_shared<ServeArgs>();
  ServiceOptions& o = args->options;
  CLI::App* cmd = app.add_subcommand("serve", "Processing service: HTTP API and a persistent job queue over sessions");
  cmd->add_option("--root", o.root, "folder of the sessions (job paths are relative to it)")->required();
  cmd->add_option("--listen", o.listen, "HOST:PORT; a non-loopback host requires a token")->capture_default_str();
  cmd->add_option("--workers", o.workers, "jobs run at once")->capture_default_str();
  cmd->add_option("--token-file", args->token_file,
                  "file holding the bearer token (else $M23_SERVE_TOKEN; never on the command line)");
  cmd->add_option("--processor", o.processor, "processor executable (default: this merge23d)");
  cmd->add_option("--db", o.db_path, "job database (default: ROOT/.merge23d-serve.sqlite)");
  cmd->add_option("--jobs-dir", o.jobs_dir, "per-job config and logs (default: ROOT/.merge23d-serve-jobs)");
  cmd->add_option("--cancel-grace-ms", o.cancel_grace_ms, "SIGTERM to SIGKILL when stopping a processor, ms")
      ->capture_default_str();
  cmd->add_option("--executor", o.executor, "where jobs run: local (processes here) or slurm (an sbatch job each)")
      ->check(CLI::IsMember({"local", "slurm"}))
      ->capture_default_str();
  cmd->add_option("--slurm-poll-ms", o.slurm_poll_ms, "--executor slurm: how often a job's state is asked for, ms")
      ->capture_default_str();
  AddOptionFlags(cmd, &o.slurm, "");
  cmd->callback([run, args] { *run = [args] { return RunServe(*args); }; });
}

}  // namespace m23::apps
