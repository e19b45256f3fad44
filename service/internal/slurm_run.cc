#include "service/internal/slurm_run.h"

#include <fstream>
#include <sstream>

#include "core/file_util.h"
#include "core/logging.h"
#include "core/subprocess.h"

namespace m23 {
namespace fs = std::filesystem;
namespace {

fs::path ResultFile(const ProcessorCommand& command, const std::string& id) {
  return command.log_file.parent_path() / ("result-" + id + ".json");
}

// The last line of `text` that parses as a JSON object (the processor's result), else null.
Json LastJsonObject(const std::string& text) {
  Json last;
  std::istringstream lines(text);
  for (std::string line; std::getline(lines, line);) {
    Json parsed = Json::parse(line, nullptr, false);
    if (parsed.is_object()) last = std::move(parsed);
  }
  return last;
}

// "1:0" -> exit status 1, signal 0.
void ReadExitCode(const std::string& text, ProcessorOutcome* outcome) {
  int status = 0, signal = 0;
  if (std::sscanf(text.c_str(), "%d:%d", &status, &signal) != 2) return;
  if (signal != 0) {
    outcome->signal = signal;
    outcome->exit_code.reset();
  } else {
    outcome->exit_code = status;
  }
}

}  // namespace

StatusOr<std::unique_ptr<SlurmRun>> SlurmRun::Submit(const ProcessorCommand& command, const std::string& name,
                                                     const SlurmOptions& options, SlurmClient* client) {
  const fs::path dir = command.log_file.parent_path();
  const std::string script =
      "#!/bin/bash\n"
      "# An attempt of a merge23d serve job on Slurm, written by the service (docs/scale-out.md).\n"
      "set -u\n"
      "result=" +
      ShellQuote(dir.string()) + "/result-$SLURM_JOB_ID.json\n" + ShellQuote(command.Argv()) + " 2>> " +
      ShellQuote(command.log_file.string()) +
      " > \"$result.tmp\" < /dev/null\n"
      "status=$?\n"
      "mv -f \"$result.tmp\" \"$result\"\n"
      "exit $status\n";
  const fs::path script_file = dir / "slurm-task.sh";
  M23_RETURN_IF_ERROR(WriteFileAtomic(script_file, script));
  fs::permissions(script_file, fs::perms::owner_exec, fs::perm_options::add);
  std::vector<std::string> args = options.SbatchArgs();
  args.insert(args.begin(),
              {"--job-name=" + name, "--output=" + (dir / "slurm-%j.log").string(), "--chdir=" + dir.string()});
  M23_ASSIGN_OR_RETURN(const std::string id, client->Submit(args, script_file));
  return Attach(command, id, client);
}

std::unique_ptr<SlurmRun> SlurmRun::Attach(const ProcessorCommand& command, const std::string& id,
                                           SlurmClient* client) {
  std::unique_ptr<SlurmRun> run(new SlurmRun);
  run->command_ = command;
  run->id_ = id;
  run->client_ = client;
  std::error_code error;
  run->log_offset_ = fs::file_size(command.log_file, error);  // only this attempt's lines
  if (error) run->log_offset_ = 0;
  return run;
}

bool SlurmRun::Traceable(const ProcessorCommand& command, const std::string& id, SlurmClient* client) {
  if (fs::exists(ResultFile(command, id))) return true;
  const StatusOr<std::vector<SlurmTask>> tasks = client->Tasks(id);
  return !tasks.ok() || !tasks->empty();  // a Slurm that does not answer now may still know it
}

bool SlurmRun::Poll(const std::function<void(const std::string&)>& on_log_line, std::chrono::seconds give_up) {
  ReadLog(on_log_line);
  // Slurm first, then the result: a job Slurm reports ended renamed its result before it ended.
  const StatusOr<std::vector<SlurmTask>> tasks = client_->Tasks(id_);
  const auto now = std::chrono::steady_clock::now();
  if (!tasks.ok()) {
    if (now - last_answer_ < give_up) {
      GetLogger("service")->warn("Slurm job {}: {} (trying again)", id_, tasks.status().message());
      return false;
    }
    how_ = "Slurm did not answer about job " + id_ + " for " + std::to_string(give_up.count()) +
           " s: " + tasks.status().message();
    return true;
  }
  last_answer_ = now;
  const fs::path result = ResultFile(command_, id_);
  const bool known = !tasks->empty();
  if (known && tasks->front().active() && !fs::exists(result)) return false;
  ReadLog(on_log_line);
  if (known) ReadExitCode(tasks->front().exit_code, &outcome_);
  how_ = "Slurm job " + id_ + (known ? " " + tasks->front().state + " (exit " + tasks->front().exit_code + ")" : "");
  if (const StatusOr<std::string> text = ReadTextFile(result); text.ok()) {
    outcome_.result = LastJsonObject(*text);
    // Slurm may already have forgotten the job: the result then says how it went.
    if (!known && outcome_.result.is_object()) outcome_.exit_code = outcome_.result.value("status", "") == "ok" ? 0 : 1;
  } else {
    how_ += known ? " ended without a result" : " is no longer known to Slurm and left no result";
    how_ += "; its Slurm log: " + (command_.log_file.parent_path() / ("slurm-" + id_ + ".log")).string();
  }
  return true;
}

Status SlurmRun::Cancel() {
  return client_->Cancel(id_);
}

void SlurmRun::ReadLog(const std::function<void(const std::string&)>& on_log_line) {
  std::ifstream in(command_.log_file, std::ios::binary);
  if (!in) return;
  in.seekg(static_cast<std::streamoff>(log_offset_));
  char buffer[4096];
  while (in.read(buffer, sizeof buffer) || in.gcount() > 0) {
    log_buffer_.append(buffer, static_cast<size_t>(in.gcount()));
    log_offset_ += static_cast<uintmax_t>(in.gcount());
  }
  for (size_t end; (end = log_buffer_.find('\n')) != std::string::npos;) {
    if (on_log_line) on_log_line(log_buffer_.substr(0, end));
    log_buffer_.erase(0, end + 1);
  }
}

}  // namespace m23
