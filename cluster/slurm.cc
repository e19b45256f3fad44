#include "cluster/slurm.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <regex>
#include <sstream>

#include "core/subprocess.h"

namespace m23 {

Status SlurmOptions::Check() const {
  if (Status s = CheckOptionFields(*this); !s.ok()) return s.InTable("slurm");
  // sbatch --time: minutes, MM:SS, HH:MM:SS, D-HH, D-HH:MM, D-HH:MM:SS (and UNLIMITED).
  static const std::regex kTime(R"(UNLIMITED|infinite|\d+|\d+:\d{1,2}|\d+:\d{1,2}:\d{1,2}|\d+-\d+(:\d{1,2}){0,2})");
  if (!time_limit.empty() && !std::regex_match(time_limit, kTime)) {
    return InvalidInput("slurm.time_limit: expected minutes, HH:MM:SS or D-HH:MM:SS as sbatch --time takes it, got '" +
                        time_limit + "'");
  }
  static const std::regex kMemory(R"(\d+[KMGT]?)");
  if (!memory.empty() && !std::regex_match(memory, kMemory)) {
    return InvalidInput("slurm.memory: expected a size such as 8G or 16000M, got '" + memory + "'");
  }
  for (const std::string& a : extra_args) {
    if (a.empty() || a.find('\n') != std::string::npos) {
      return InvalidInput("slurm.extra_args: expected one sbatch argument per entry, got '" + a + "'");
    }
  }
  if (!command.empty() && !std::filesystem::path(command).is_absolute()) {
    return InvalidInput(
        "slurm.command: expected an absolute path (the nodes run it from their own working folder), got '" + command +
        "'");
  }
  return Status::Ok();
}

std::vector<std::string> SlurmOptions::SbatchArgs() const {
  std::vector<std::string> args;
  if (!partition.empty()) args.push_back("--partition=" + partition);
  if (!time_limit.empty()) args.push_back("--time=" + time_limit);
  args.push_back("--cpus-per-task=" + std::to_string(cpus_per_task));
  if (!memory.empty()) args.push_back("--mem=" + memory);
  args.insert(args.end(), extra_args.begin(), extra_args.end());
  return args;
}

StatusOr<std::string> SlurmOptions::Command() const {
  if (!command.empty()) return command;
  std::error_code error;
  const std::filesystem::path self = std::filesystem::read_symlink("/proc/self/exe", error);
  if (error) return IoError("slurm: cannot find this executable (/proc/self/exe): " + error.message());
  return self.string();
}

bool SlurmTask::active() const {
  static const char* kActive[] = {"PENDING",   "RUNNING",       "CONFIGURING", "COMPLETING", "SUSPENDED",
                                  "REQUEUED",  "REQUEUE_HOLD",  "REQUEUE_FED", "RESIZING",   "SIGNALING",
                                  "STAGE_OUT", "RESV_DEL_HOLD", "STOPPED"};
  return std::any_of(std::begin(kActive), std::end(kActive), [this](const char* s) { return state == s; });
}

namespace {

// The value of `key` in one `scontrol -o` record ("Key=value" words), or "" when absent.
std::string Field(const std::string& record, const std::string& key) {
  const std::string needle = key + "=";
  size_t at = 0;
  while ((at = record.find(needle, at)) != std::string::npos) {
    if (at == 0 || record[at - 1] == ' ') {
      const size_t start = at + needle.size();
      return record.substr(start, record.find(' ', start) - start);
    }
    at += needle.size();
  }
  return "";
}

// "0-4%2", "2,5-7", "1-9:2": each index; false when malformed.
bool ExpandIndices(std::string spec, std::vector<int>* out) {
  spec = spec.substr(0, spec.find('%'));
  std::stringstream parts(spec);
  for (std::string part; std::getline(parts, part, ',');) {
    int first = 0, last = 0, step = 1;
    char dash = 0, colon = 0;
    std::istringstream in(part);
    if (!(in >> first)) return false;
    last = first;
    if (in >> dash) {
      if (dash != '-' || !(in >> last)) return false;
      if (in >> colon && (colon != ':' || !(in >> step) || step < 1)) return false;
    }
    if (last < first || last - first > 10000000) return false;
    for (int i = first; i <= last; i += step) out->push_back(i);
  }
  return !out->empty();
}

}  // namespace

StatusOr<std::vector<SlurmTask>> ParseScontrolJobs(const std::string& text) {
  std::vector<SlurmTask> tasks;
  std::istringstream lines(text);
  int number = 0;
  for (std::string line; std::getline(lines, line);) {
    ++number;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    SlurmTask task;
    task.job_id = Field(line, "JobId");
    task.state = Field(line, "JobState");
    task.reason = Field(line, "Reason");
    task.exit_code = Field(line, "ExitCode");
    if (task.job_id.empty() || task.state.empty()) {
      return InvalidInput("scontrol show job: line " + std::to_string(number) +
                          " has no JobId or JobState: " + line.substr(0, 120));
    }
    const std::string indices = Field(line, "ArrayTaskId");
    if (indices.empty() || indices == "N/A") {
      tasks.push_back(task);
      continue;
    }
    std::vector<int> expanded;
    if (!ExpandIndices(indices, &expanded)) {
      return InvalidInput("scontrol show job: line " + std::to_string(number) + ": ArrayTaskId '" + indices +
                          "' is not a list of indices");
    }
    for (int i : expanded) {
      SlurmTask t = task;
      t.array_index = i;
      tasks.push_back(t);
    }
  }
  std::sort(tasks.begin(), tasks.end(),
            [](const SlurmTask& a, const SlurmTask& b) { return a.array_index < b.array_index; });
  return tasks;
}

namespace {

class SlurmCommands : public SlurmClient {
 public:
  explicit SlurmCommands(int timeout_ms) : timeout_(timeout_ms) {}

  StatusOr<std::string> Submit(const std::vector<std::string>& args, const std::filesystem::path& script) override {
    std::vector<std::string> argv = {"sbatch", "--parsable"};
    argv.insert(argv.end(), args.begin(), args.end());
    argv.push_back(script.string());
    M23_ASSIGN_OR_RETURN(const CommandOutput out, Run(argv));
    if (out.exit_code != 0) return Failed("sbatch refused the job: " + Trimmed(out.err + out.out));
    // "123" or "123;cluster".
    std::string id = Trimmed(out.out);
    id = id.substr(0, id.find(';'));
    if (id.empty() || id.find_first_not_of("0123456789") != std::string::npos) {
      return Failed("sbatch printed no job id: '" + Trimmed(out.out) + "'");
    }
    return id;
  }

  StatusOr<std::vector<SlurmTask>> Tasks(const std::string& id) override {
    M23_ASSIGN_OR_RETURN(const CommandOutput out, Run({"scontrol", "show", "job", "-o", id}));
    if (out.exit_code != 0) {
      if (out.err.find("Invalid job id") != std::string::npos) return std::vector<SlurmTask>{};
      return Failed("scontrol show job " + id + " failed: " + Trimmed(out.err + out.out));
    }
    return ParseScontrolJobs(out.out);
  }

  Status Cancel(const std::string& id) override {
    M23_ASSIGN_OR_RETURN(const CommandOutput out, Run({"scancel", id}));
    if (out.exit_code != 0) return Failed("scancel " + id + " failed: " + Trimmed(out.err + out.out));
    return Status::Ok();
  }

 private:
  StatusOr<CommandOutput> Run(const std::vector<std::string>& argv) const {
    StatusOr<CommandOutput> out = RunCommand(argv, std::chrono::milliseconds(timeout_));
    if (out.status().code() == StatusCode::kNotFound) {
      return NotFound("slurm: " + argv[0] +
                      " is not on PATH: this is not a Slurm submit host (install Slurm's client commands, or "
                      "run without --slurm)");
    }
    return out;
  }
  static std::string Trimmed(const std::string& s) {
    const size_t b = s.find_first_not_of(" \t\r\n");
    if (b == std::string::npos) return "";
    return s.substr(b, s.find_last_not_of(" \t\r\n") - b + 1);
  }
  int timeout_;
};

}  // namespace

std::unique_ptr<SlurmClient> MakeSlurmCommands(int timeout_ms) {
  return std::make_unique<SlurmCommands>(timeout_ms);
}

}  // namespace m23
