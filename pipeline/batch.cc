#include "pipeline/batch.h"

#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <map>
#include <thread>

#include "core/file_util.h"
#include "core/logging.h"
#include "core/subprocess.h"
#include "core/time.h"

namespace m23 {

namespace fs = std::filesystem;

BatchRow BatchRow::FromResult(const std::string& session, const ProcessResult& result) {
  return {session, result.status.ok() ? "ok" : "failed: " + result.status.message(), KeyMetrics(result.metrics),
          result.seconds};
}

BatchRow BatchRow::FromJson(const std::string& session, const Json& result) {
  BatchRow row;
  row.session = session;
  if (!result.is_object() || !result.contains("status") || !result["status"].is_string()) {
    row.status = "failed: its result is not process's JSON";
    return row;
  }
  const std::string message = result.value("message", std::string());
  row.status = result["status"] == "ok" ? "ok" : "failed: " + message;
  row.seconds = result.contains("seconds") && result["seconds"].is_number() ? result["seconds"].get<double>() : 0;
  if (result.contains("metrics")) row.metrics = KeyMetrics(result["metrics"]);
  return row;
}

StatusOr<std::vector<fs::path>> FindSessions(const fs::path& root) {
  std::vector<fs::path> sessions;
  std::error_code error;
  // Absolute: the table names each session the same way wherever the batch ran.
  for (auto it = fs::recursive_directory_iterator(fs::absolute(root).lexically_normal(), error);
       !error && it != fs::recursive_directory_iterator(); it.increment(error)) {
    if (it->is_directory() && fs::exists(it->path() / "session.json")) {
      sessions.push_back(it->path());
      it.disable_recursion_pending();
    }
  }
  if (error) return IoError("process --all: cannot list " + root.string() + ": " + error.message());
  std::sort(sessions.begin(), sessions.end());
  if (sessions.empty())
    return NotFound("process --all: no session (a folder with session.json) under " + root.string());
  return sessions;
}

std::string KeyMetrics(const Json& m) {
  std::string out;
  if (!m.is_object()) return out;
  try {
    if (m.contains("merge") && m["merge"].contains("rms_ratio")) {
      out += fmt::format("rms x{:.2f} normals x{:.2f}", m["merge"]["rms_ratio"].get<double>(),
                         m["merge"]["normal_ratio"].get<double>());
    }
    if (m.contains("ps")) {
      for (const auto& [view, v] : m["ps"].items()) {
        if (v.contains("normal_error_mean_deg")) {
          out += fmt::format("{}ps {} {:.1f} deg", out.empty() ? "" : ", ", view,
                             v["normal_error_mean_deg"].get<double>());
          break;
        }
      }
    }
  } catch (const Json::exception&) {
    // Numbers of another shape (a result written by another version): the row goes without them.
  }
  return out;
}

std::string FormatBatchTable(const std::vector<BatchRow>& rows) {
  std::string out = fmt::format("{:<50} {:>8}  {:<40} {}\n", "session", "time s", "key metrics", "status");
  for (const BatchRow& r : rows)
    out += fmt::format("{:<50} {:>8.1f}  {:<40} {}\n", r.session, r.seconds, r.metrics, r.status);
  return out;
}

Json BatchTableJson(const std::vector<BatchRow>& rows) {
  Json table = Json::array();
  for (const BatchRow& r : rows) {
    table.push_back({{"session", r.session}, {"status", r.status}, {"seconds", r.seconds}, {"metrics", r.metrics}});
  }
  return table;
}

Status BatchStatus(const std::vector<BatchRow>& rows) {
  const auto failed = std::count_if(rows.begin(), rows.end(), [](const BatchRow& r) { return !r.ok(); });
  if (failed == 0) return Status::Ok();
  return Failed(fmt::format("process --all: {} of {} sessions failed", failed, rows.size()));
}

StatusOr<std::vector<BatchRow>> RunLocalBatch(const BatchOptions& options, const std::atomic<bool>* stop) {
  M23_ASSIGN_OR_RETURN(const std::vector<fs::path> sessions, FindSessions(options.root));
  std::vector<BatchRow> rows(sessions.size());
  std::atomic<size_t> next{0};
  auto worker = [&] {
    for (size_t i; (i = next++) < sessions.size();) {
      if (stop && stop->load()) break;
      ProcessOptions process = options.process;
      process.session = sessions[i];
      process.stop = stop;
      rows[i] = BatchRow::FromResult(sessions[i].string(), RunProcess(process));
    }
  };
  std::vector<std::thread> threads;
  for (int j = 0; j < std::max(1, options.jobs); ++j) threads.emplace_back(worker);
  for (auto& t : threads) t.join();
  return rows;
}

// ---- Slurm ------------------------------------------------------------------------------------

namespace {

Json RowToJson(const BatchRow& r) {
  return {{"session", r.session}, {"status", r.status}, {"seconds", r.seconds}, {"metrics", r.metrics}};
}

// The submitting user's index of batches: <state home>/merge23d/slurm/<job id> holds the batch folder.
fs::path IndexDir() {
  if (const char* state = std::getenv("XDG_STATE_HOME"); state && *state) return fs::path(state) / "merge23d" / "slurm";
  if (const char* home = std::getenv("HOME"); home && *home) return fs::path(home) / ".local/state/merge23d/slurm";
  return {};
}

// The script every task runs. Paths are quoted for the shell; nothing else is interpolated.
std::string TaskScript(const fs::path& dir, const std::string& command, const BatchOptions& options, bool config) {
  std::vector<std::string> argv = {"--run", options.process.run};
  if (config) argv.insert(argv.end(), {"--config", (dir / "config.toml").string()});
  if (!options.process.steps.empty()) {
    std::string steps;
    for (const std::string& s : options.process.steps) steps += (steps.empty() ? "" : ",") + s;
    argv.insert(argv.end(), {"--steps", steps});
  }
  if (options.process.force) argv.push_back("--force");
  if (!options.process.mesh.empty()) argv.insert(argv.end(), {"--mesh", fs::absolute(options.process.mesh).string()});
  argv.push_back("--json");
  const std::string line =
      ShellQuote(std::vector<std::string>{command, "process"}) + " \"$session\" " + ShellQuote(argv);
  return "#!/bin/bash\n"
         "# One task of a `merge23d process --all --slurm` job array, written by merge23d (docs/scale-out.md).\n"
         "set -u\n"
         "dir=" +
         ShellQuote(dir.string()) +
         "\n"
         "session=$(sed -n \"$((SLURM_ARRAY_TASK_ID + 1))p\" \"$dir/sessions.txt\")\n"
         "result=\"$dir/result-$SLURM_ARRAY_TASK_ID.json\"\n"
         "echo \"merge23d task $SLURM_ARRAY_TASK_ID of job $SLURM_ARRAY_JOB_ID on $(hostname): $session\" >&2\n"
         "# The result appears whole, by rename, only once process has ended.\n" +
         line +
         " > \"$result.tmp-$$\"\n"
         "status=$?\n"
         "mv -f \"$result.tmp-$$\" \"$result\"\n"
         "exit $status\n";
}

// The last non-empty line of a task's log, or "".
std::string LastLogLine(const fs::path& log) {
  std::ifstream in(log);
  std::string line, last;
  while (std::getline(in, line))
    if (line.find_first_not_of(" \t\r") != std::string::npos) last = line;
  return last;
}

}  // namespace

StatusOr<SlurmBatch> SubmitSlurmBatch(const BatchOptions& options, const SlurmOptions& slurm, SlurmClient* client) {
  M23_RETURN_IF_ERROR(slurm.Check());
  M23_ASSIGN_OR_RETURN(const std::string command, slurm.Command());
  M23_ASSIGN_OR_RETURN(const std::vector<fs::path> sessions, FindSessions(options.root));
  SlurmBatch batch;
  for (const fs::path& session : sessions) {
    const std::string path = session.string();
    if (path.find('\n') != std::string::npos) {
      return InvalidInput("process --all --slurm: a session folder's name holds a line break: " + path);
    }
    ProcessOptions plan = options.process;
    plan.session = session;
    plan.plan_only = true;
    const ProcessResult planned = RunProcess(plan);
    // A session whose plan fails (a malformed session, say) is submitted too: its task reports
    // why on the node, as the local --all would.
    if (planned.status.ok() && !planned.HasStepsToRun()) {
      batch.up_to_date.push_back(BatchRow::FromResult(session.string(), planned));
    } else {
      batch.sessions.push_back(path);
    }
  }
  if (batch.sessions.empty()) return batch;

  const fs::path root = fs::absolute(options.root).lexically_normal();
  std::string when = UtcTimestampNow();
  when.erase(std::remove_if(when.begin(), when.end(), [](char c) { return c == ':' || c == '-'; }), when.end());
  batch.dir = root / ".slurm" / (when + "-" + std::to_string(getpid()));
  // Nothing is written outside ROOT, whatever links .slurm holds.
  M23_RETURN_IF_ERROR(CheckConfinedTo(root, batch.dir));
  M23_RETURN_IF_ERROR(EnsureDirectory(batch.dir));
  std::string list;
  for (const std::string& s : batch.sessions) list += s + "\n";
  M23_RETURN_IF_ERROR(WriteFileAtomic(batch.dir / "sessions.txt", list));
  const bool config = !options.process.config.empty();
  if (config) {
    M23_ASSIGN_OR_RETURN(const std::string text, ReadTextFile(options.process.config));
    M23_RETURN_IF_ERROR(WriteFileAtomic(batch.dir / "config.toml", text));
  }
  M23_RETURN_IF_ERROR(WriteFileAtomic(batch.dir / "task.sh", TaskScript(batch.dir, command, options, config)));
  fs::permissions(batch.dir / "task.sh", fs::perms::owner_exec | fs::perms::group_exec, fs::perm_options::add);

  std::vector<std::string> args = slurm.SbatchArgs();
  std::string array = "--array=0-" + std::to_string(batch.sessions.size() - 1);
  if (slurm.max_running > 0) array += "%" + std::to_string(slurm.max_running);
  args.insert(args.begin(), {array, "--job-name=merge23d-process", "--output=" + (batch.dir / "task-%a.log").string(),
                             "--chdir=" + batch.dir.string()});
  M23_ASSIGN_OR_RETURN(batch.job_id, client->Submit(args, batch.dir / "task.sh"));

  Json up = Json::array();
  for (const BatchRow& r : batch.up_to_date) up.push_back(RowToJson(r));
  const Json record = {{"job_id", batch.job_id},     {"submitted", UtcTimestampNow()}, {"root", root.string()},
                       {"run", options.process.run}, {"sessions", batch.sessions},     {"up_to_date", up}};
  M23_RETURN_IF_ERROR(WriteJsonFile(batch.dir / "batch.json", record));
  if (const fs::path index = IndexDir(); !index.empty()) {
    // Best effort: without it, --status needs --all ROOT.
    if (EnsureDirectory(index).ok()) (void)WriteFileAtomic(index / batch.job_id, batch.dir.string() + "\n");
  }
  GetLogger("process")->info("submitted Slurm job {}: {} sessions, batch folder {}", batch.job_id,
                             batch.sessions.size(), batch.dir.string());
  return batch;
}

StatusOr<SlurmBatchState> PollSlurmBatch(const SlurmBatch& batch, SlurmClient* client) {
  // Slurm first, then the results: a task Slurm reports ended renamed its result before it ended.
  M23_ASSIGN_OR_RETURN(const std::vector<SlurmTask> tasks, client->Tasks(batch.job_id));
  std::map<int, SlurmTask> by_index;
  for (const SlurmTask& t : tasks) by_index[t.array_index] = t;
  SlurmBatchState state;
  std::vector<BatchRow> rows = batch.up_to_date;
  for (size_t i = 0; i < batch.sessions.size(); ++i) {
    const int index = static_cast<int>(i);
    const fs::path result = batch.dir / ("result-" + std::to_string(i) + ".json");
    const fs::path log = batch.dir / ("task-" + std::to_string(i) + ".log");
    if (fs::exists(result)) {
      StatusOr<Json> json = ReadJsonFile(result);
      BatchRow row = json.ok() ? BatchRow::FromJson(batch.sessions[i], *json)
                               : BatchRow{batch.sessions[i], "failed: " + json.status().message(), "", 0};
      rows.push_back(row);
      ++state.finished;
      continue;
    }
    const auto it = by_index.find(index);
    if (it != by_index.end() && it->second.active()) {
      (it->second.state == "PENDING" ? state.queued : state.running) += 1;
      rows.push_back({batch.sessions[i], it->second.state == "PENDING" ? "queued" : "running", "", 0});
      continue;
    }
    const std::string how = it == by_index.end()
                                ? "Slurm no longer lists it"
                                : "Slurm reports " + it->second.state + " (exit " + it->second.exit_code + ")";
    const std::string last = LastLogLine(log);
    rows.push_back({batch.sessions[i],
                    "failed: the task ended without a result: " + how + "; its log " + log.string() +
                        (last.empty() ? "" : " ends: " + last),
                    "", 0});
    ++state.finished;
  }
  std::sort(rows.begin(), rows.end(),
            [](const BatchRow& a, const BatchRow& b) { return fs::path(a.session) < fs::path(b.session); });
  state.rows = std::move(rows);
  return state;
}

std::string SlurmBatchState::Describe(const SlurmBatch& batch) const {
  std::string out = fmt::format("Slurm job {}: {} tasks, {} queued, {} running, {} finished; batch folder {}\n",
                                batch.job_id, batch.sessions.size(), queued, running, finished, batch.dir.string());
  for (size_t i = 0; i < batch.sessions.size(); ++i) {
    for (const BatchRow& r : rows) {
      if (r.session == batch.sessions[i]) out += fmt::format("  task {:>4}  {}  {}\n", i, r.session, r.status);
    }
  }
  return out;
}

StatusOr<SlurmBatch> FindSlurmBatch(const std::string& job_id, const fs::path& root) {
  if (job_id.empty() || job_id.find_first_not_of("0123456789") != std::string::npos) {
    return InvalidInput("process --status: expected a Slurm job id (digits), got '" + job_id + "'");
  }
  std::vector<fs::path> candidates;
  if (const fs::path index = IndexDir(); !index.empty()) {
    if (StatusOr<std::string> dir = ReadTextFile(index / job_id); dir.ok()) {
      std::string d = *dir;
      while (!d.empty() && (d.back() == '\n' || d.back() == '\r')) d.pop_back();
      candidates.push_back(d);
    }
  }
  std::error_code error;
  if (!root.empty()) {
    for (const auto& entry : fs::directory_iterator(root / ".slurm", error)) candidates.push_back(entry.path());
  }
  for (const fs::path& dir : candidates) {
    StatusOr<Json> record = ReadJsonFile(dir / "batch.json");
    if (!record.ok() || !record->is_object() || record->value("job_id", std::string()) != job_id) continue;
    try {
      SlurmBatch batch;
      batch.job_id = job_id;
      batch.dir = dir;
      batch.sessions = (*record)["sessions"].get<std::vector<std::string>>();
      for (const Json& r : (*record)["up_to_date"]) {
        batch.up_to_date.push_back({r.at("session").get<std::string>(), r.at("status").get<std::string>(),
                                    r.at("metrics").get<std::string>(), r.at("seconds").get<double>()});
      }
      return batch;
    } catch (const Json::exception& e) {
      return InvalidInput((dir / "batch.json").string() + ": malformed: " + e.what());
    }
  }
  return NotFound(
      "process --status: no batch of Slurm job " + job_id + " in " +
      (IndexDir().empty() ? std::string("(no $HOME)") : (IndexDir() / job_id).string()) +
      (root.empty() ? "; give --all ROOT to look under ROOT/.slurm" : " or under " + (root / ".slurm").string()));
}

}  // namespace m23
