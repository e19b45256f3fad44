// merge23d process: a stored session (or every session under a folder) to an enhanced mesh.
#include <fmt/format.h>

#include <atomic>
#include <chrono>
#include <iostream>
#include <sstream>
#include <thread>

#include "apps/command.h"
#include "apps/option_flags.h"
#include "cluster/slurm.h"
#include "core/logging.h"
#include "core/progress.h"
#include "pipeline/batch.h"
#include "pipeline/process.h"

namespace m23::apps {
namespace {

struct ProcessArgs {
  ProcessOptions options;
  std::string steps;
  std::string all;
  int jobs = 1;
  bool slurm_submit = false;  // --slurm
  SlurmOptions slurm;
  bool wait = false;
  std::string status;  // --status JOBID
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

Status PrintRows(const std::vector<BatchRow>& rows, bool json) {
  if (json)
    PrintJson(DumpJson(BatchTableJson(rows)));
  else
    std::cout << FormatBatchTable(rows);
  return BatchStatus(rows);
}

BatchOptions Batch(const ProcessArgs& args) {
  BatchOptions batch;
  batch.root = args.all;
  batch.process = args.options;
  batch.process.steps = Split(args.steps);
  batch.jobs = args.jobs;
  return batch;
}

Status RunAll(const ProcessArgs& args, const std::atomic<bool>* stop) {
  M23_ASSIGN_OR_RETURN(const std::vector<BatchRow> rows, RunLocalBatch(Batch(args), stop));
  return PrintRows(rows, args.json);
}

// Follows a batch until every task has ended, with a progress bar (plain lines in a log), then
// prints the summary table.
Status WaitForBatch(const SlurmBatch& batch, SlurmClient* client, bool json) {
  Progress progress("Slurm job " + batch.job_id, static_cast<int64_t>(batch.sessions.size()));
  // A controller that does not answer for a while (a restart, a busy moment) is waited out for a
  // minute before giving up; the job goes on either way.
  constexpr int kMaxFailedPolls = 30;
  for (int failed_polls = 0;; std::this_thread::sleep_for(std::chrono::seconds(2))) {
    StatusOr<SlurmBatchState> polled = PollSlurmBatch(batch, client);
    if (!polled.ok()) {
      if (++failed_polls < kMaxFailedPolls) {
        GetLogger("process")->warn("Slurm job {}: {} (trying again)", batch.job_id, polled.status().message());
        continue;
      }
      return Failed(polled.status().message() + "; the job goes on: merge23d process --status " + batch.job_id);
    }
    failed_polls = 0;
    const SlurmBatchState& state = *polled;
    progress.Update(state.finished);
    if (state.done()) {
      progress.Finish();
      return PrintRows(state.rows, json);
    }
  }
}

Status RunAllOnSlurm(const ProcessArgs& args) {
  const std::unique_ptr<SlurmClient> client = MakeSlurmCommands(args.slurm.command_timeout_ms);
  M23_ASSIGN_OR_RETURN(const SlurmBatch batch, SubmitSlurmBatch(Batch(args), args.slurm, client.get()));
  if (batch.job_id.empty()) {
    std::cerr << "process --all --slurm: every session is up to date; nothing submitted\n";
    return PrintRows(batch.up_to_date, args.json);
  }
  std::cerr << fmt::format("submitted Slurm job {}: {} sessions to process, {} up to date; batch folder {}\n",
                           batch.job_id, batch.sessions.size(), batch.up_to_date.size(), batch.dir.string());
  if (args.wait) return WaitForBatch(batch, client.get(), args.json);
  std::cerr << fmt::format("follow it with: merge23d process --status {} (--wait to wait for it)\n", batch.job_id);
  if (args.json) PrintJson(DumpJson(Json{{"job_id", batch.job_id}, {"dir", batch.dir.string()}}));
  return Status::Ok();
}

Status ShowStatus(const ProcessArgs& args) {
  M23_ASSIGN_OR_RETURN(const SlurmBatch batch, FindSlurmBatch(args.status, args.all));
  const std::unique_ptr<SlurmClient> client = MakeSlurmCommands(args.slurm.command_timeout_ms);
  if (args.wait) return WaitForBatch(batch, client.get(), args.json);
  M23_ASSIGN_OR_RETURN(const SlurmBatchState state, PollSlurmBatch(batch, client.get()));
  if (args.json) {
    PrintJson(DumpJson(Json{{"job_id", batch.job_id},
                            {"queued", state.queued},
                            {"running", state.running},
                            {"finished", state.finished},
                            {"rows", BatchTableJson(state.rows)}}));
  } else {
    std::cout << state.Describe(batch);
  }
  return Status::Ok();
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
  cmd->add_flag("--slurm", args->slurm_submit,
                "--all: submit one Slurm job array (a task per session not up to date) instead of processing here");
  cmd->add_flag("--wait", args->wait, "--slurm, --status: follow the job until it ends, then print the summary");
  cmd->add_option("--status", args->status, "report each task of the Slurm job JOBID that --all --slurm submitted");
  AddOptionFlags(cmd, &args->slurm, "");  // flags only: the --config file holds what the steps hash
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
      if (!args->status.empty()) return ShowStatus(*args);
      if (args->slurm_submit) {
        if (args->all.empty()) return InvalidInput("process: --slurm needs --all ROOT");
        return RunAllOnSlurm(*args);
      }
      if (args->wait) return InvalidInput("process: --wait goes with --slurm or --status");
      if (!args->all.empty()) return RunAll(*args, &stop);
      if (args->options.session.empty()) return InvalidInput("process: give a session folder or --all ROOT");
      return RunOne(*args, &stop);
    };
  });
}

}  // namespace m23::apps
