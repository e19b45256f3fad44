// merge23d process: a stored session (or every session under a folder) to an enhanced mesh.
#include <fmt/format.h>

#include <atomic>
#include <iostream>
#include <mutex>
#include <sstream>
#include <thread>

#include "apps/command.h"
#include "pipeline/process.h"

namespace m23::apps {
namespace {

struct ProcessArgs {
  ProcessOptions options;
  std::string steps;
  std::string all;
  int jobs = 1;
  bool json = false;
  bool help_config = false;  // print the config keys and exit
};

std::vector<std::string> Split(const std::string& list) {
  std::vector<std::string> out;
  std::stringstream in(list);
  for (std::string item; std::getline(in, item, ',');) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

// One short line of key numbers for the summary table.
std::string KeyMetrics(const Json& m) {
  std::string out;
  if (m.contains("merge") && m["merge"].contains("rms_ratio")) {
    out += fmt::format("rms x{:.2f} normals x{:.2f}", m["merge"]["rms_ratio"].get<double>(),
                       m["merge"]["normal_ratio"].get<double>());
  }
  if (m.contains("ps")) {
    for (const auto& [view, v] : m["ps"].items()) {
      if (v.contains("normal_error_mean_deg")) {
        out +=
            fmt::format("{}ps {} {:.1f} deg", out.empty() ? "" : ", ", view, v["normal_error_mean_deg"].get<double>());
        break;
      }
    }
  }
  return out;
}

Status RunOne(const ProcessArgs& args, const std::atomic<bool>* stop) {
  ProcessOptions options = args.options;
  options.steps = Split(args.steps);
  options.stop = stop;
  const ProcessResult result = RunProcess(options, [](int i, int n, const std::string& step) {
    std::cerr << "progress: step " << step << " " << i << "/" << n << std::endl;
  });
  if (args.json) {
    PrintJson(DumpJson(result.ToJson()));
  } else {
    std::cerr << result.Summary();
  }
  return result.status;
}

Status RunAll(const ProcessArgs& args, const std::atomic<bool>* stop) {
  std::vector<std::filesystem::path> sessions;
  std::error_code error;
  for (auto it = std::filesystem::recursive_directory_iterator(args.all, error);
       it != std::filesystem::recursive_directory_iterator(); it.increment(error)) {
    if (error) break;
    if (it->is_directory() && std::filesystem::exists(it->path() / "session.json")) {
      sessions.push_back(it->path());
      it.disable_recursion_pending();
    }
  }
  if (error) return IoError("process --all: cannot list " + args.all + ": " + error.message());
  std::sort(sessions.begin(), sessions.end());
  if (sessions.empty()) return NotFound("process --all: no session (a folder with session.json) under " + args.all);
  struct Row {
    std::string session, status, metrics;
    double seconds = 0;
  };
  std::vector<Row> rows(sessions.size());
  std::atomic<size_t> next{0};
  auto worker = [&] {
    for (size_t i; (i = next++) < sessions.size();) {
      if (stop->load()) break;
      ProcessOptions options = args.options;
      options.session = sessions[i];
      options.steps = Split(args.steps);
      options.stop = stop;
      const ProcessResult r = RunProcess(options);
      rows[i] = {sessions[i].string(), r.status.ok() ? "ok" : "failed: " + r.status.message(), KeyMetrics(r.metrics),
                 r.seconds};
    }
  };
  std::vector<std::thread> threads;
  for (int j = 0; j < std::max(1, args.jobs); ++j) threads.emplace_back(worker);
  for (auto& t : threads) t.join();
  int failed = 0;
  Json table = Json::array();
  std::cout << fmt::format("{:<50} {:>8}  {:<40} {}\n", "session", "time s", "key metrics", "status");
  for (const Row& r : rows) {
    failed += r.status.rfind("ok", 0) == 0 ? 0 : 1;
    table.push_back({{"session", r.session}, {"status", r.status}, {"seconds", r.seconds}, {"metrics", r.metrics}});
    if (!args.json) std::cout << fmt::format("{:<50} {:>8.1f}  {:<40} {}\n", r.session, r.seconds, r.metrics, r.status);
  }
  if (args.json) PrintJson(DumpJson(table));
  return failed ? Failed(fmt::format("process --all: {} of {} sessions failed", failed, rows.size())) : Status::Ok();
}

}  // namespace

// The config keys, from the option tables: a table per TOML table, or JSON with --json.
void PrintConfigHelp(bool json) {
  const std::vector<ProcessConfigField> fields = ProcessConfigFields();
  if (json) {
    Json out = Json::array();
    for (const ProcessConfigField& f : fields) {
      out.push_back({{"table", f.table},
                     {"key", f.field.key},
                     {"default", f.field.value},
                     {"expected", f.field.spec.Expected()},
                     {"step", f.step},
                     {"tracked", f.field.spec.tracked()},
                     {"help", f.field.spec.help()}});
    }
    PrintJson(DumpJson(out));
    return;
  }
  std::string table;
  for (const ProcessConfigField& f : fields) {
    if (f.table != table) {
      table = f.table;
      std::cout << (table == fields.front().table ? "" : "\n") << "[" << table << "]\n";
    }
    const std::string expected = f.field.spec.Expected();
    std::cout << fmt::format("{} = {}  # {}{}; {}\n", f.field.key, f.field.value.dump(), f.field.spec.help(),
                             expected.empty() ? "" : " (" + expected + ")",
                             f.field.spec.tracked() ? "re-runs " + f.step : "speed only, no re-run");
  }
}

void RegisterProcess(CLI::App& app, Runner* run) {
  auto args = std::make_shared<ProcessArgs>();
  CLI::App* cmd = app.add_subcommand(
      "process", "Reprocess a stored session: calibrate, ps, align, merge, report (unchanged steps skipped)");
  cmd->add_option("session", args->options.session, "the session folder");
  cmd->add_option("--all", args->all, "process every session under this folder instead");
  cmd->add_option("--jobs", args->jobs, "--all: sessions processed at once, 1 to 64")
      ->check(CLI::Range(1, 64))
      ->capture_default_str();
  cmd->add_option("--mesh", args->options.mesh,
                  "the coarse scan (PLY/OBJ); default for virtual sessions: the truth smoothed");
  CLI::Option* steps = cmd->add_option("--steps", args->steps, "comma-separated steps to run (default: all)");
  cmd->add_option("--config", args->options.config,
                  "TOML with [ps], [align], [blend], [enhance], [snap], [merge] tables and [process] run");
  cmd->add_option("--run", args->options.run, "run name: outputs under SESSION/processed/<run>/")
      ->capture_default_str();
  cmd->add_flag("--force", args->options.force, "redo the chosen steps even when up to date");
  cmd->add_flag("--json", args->json, "print a JSON result on stdout");
  cmd->add_flag("--help-config", args->help_config,
                "print every key a --config file may set: table, key, default, bounds, the step it re-runs, help");
  cmd->callback([run, args, steps] {
    const bool steps_given = steps->count() > 0;
    *run = [args, steps_given]() -> Status {
      if (args->help_config) {
        PrintConfigHelp(args->json);
        return Status::Ok();
      }
      if (steps_given && Split(args->steps).empty()) {
        return InvalidInput("process: --steps: expected step names separated by commas, got '" + args->steps + "'");
      }
      if (!args->all.empty() && !args->options.session.empty()) {
        return InvalidInput("process: give a session folder or --all ROOT, not both (got " +
                            args->options.session.string() + " and --all " + args->all + ")");
      }
      // No signal handler: SIGTERM and Ctrl-C end the process at once. That is safe by design (a
      // step is committed by one rename; the next run removes the abandoned temporary folder and
      // resumes), and it lets the service cancel a job, or its death stop an orphan, promptly.
      std::atomic<bool> stop{false};
      if (!args->all.empty()) return RunAll(*args, &stop);
      if (args->options.session.empty()) return InvalidInput("process: give a session folder or --all ROOT");
      return RunOne(*args, &stop);
    };
  });
}

}  // namespace m23::apps
