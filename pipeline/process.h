// `merge23d process`: a stored session to an enhanced mesh, step by step, headless
// (docs/processing.md).
//
// Steps, in order: calibrate (lights from the spheres), ps (normals, albedo, mask per view), align
// (each view's pose on the coarse mesh: the merge pipeline's first pass, the slow part), merge
// (RunMergePipeline from those poses: blend, enhance, later passes; the same code as `merge23d
// merge`), report (report.html). Each writes SESSION/processed/<run>/<step>/ with a stamp.json: the hash of
// its inputs (the previous steps' stamps, the frames, the coarse mesh) and parameters, the software
// version, its metrics. A step whose stamp matches is skipped; a step runs into a temporary folder
// renamed into place only on success, so a failing or interrupted run never replaces good outputs,
// and the next run resumes from the first step whose stamp is missing or stale.
#pragma once

#include <atomic>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "core/json.h"
#include "core/options.h"
#include "core/status.h"

namespace m23 {

/// The steps, in order.
const std::vector<std::string>& ProcessSteps();

struct ProcessOptions {
  std::filesystem::path session;  ///< The session folder.
  /// The coarse scan (PLY/OBJ). Empty: a virtual-rig session's truth smoothed as the paper does
  /// (sigma = 4 mean edge lengths); otherwise align needs it.
  std::filesystem::path mesh;
  std::vector<std::string> steps;  ///< Steps to run (empty: all); the others must be up to date.
  /// TOML with [ps], [align], [blend], [enhance], [snap], [merge] tables (the option structs'
  /// fields) and [process] run = "name". Its effective values are recorded in each stamp.
  std::filesystem::path config;
  bool force = false;  ///< Redo the chosen steps even when their stamps match.
  /// Only find which steps would run (state "to run"); read the stamps, write nothing. What
  /// batch runs use to submit only the sessions that are not up to date.
  bool plan_only = false;
  std::string run = "default";  ///< SESSION/processed/<run>/ (a folder name).
  /// Set from outside to stop between steps (the step in progress finishes or is abandoned whole).
  const std::atomic<bool>* stop = nullptr;

  Status Check() const;
};

/// What one step did.
struct StepOutcome {
  std::string name;
  std::string state;  ///< "done", "skipped" (stamp matched), "failed", "not run", "to run" (plan_only).
  std::string hash;   ///< Its input hash.
  double seconds = 0;
  std::string message;
  Json metrics;
};

struct ProcessResult {
  std::filesystem::path run_dir;
  std::vector<StepOutcome> steps;
  Status status;  ///< Ok when every chosen step is done or skipped.
  double seconds = 0;
  Json metrics;  ///< Key numbers of the run (calibration, ps, alignment, enhancement errors).
  /// A plan_only result with a step that would run.
  bool HasStepsToRun() const;
  Json ToJson() const;
  std::string Summary() const;
};

/// One key a `--config` file may set, as its option table states it.
struct ProcessConfigField {
  std::string table;  ///< TOML table: "ps", "align", "blend", "enhance", "snap", "merge".
  std::string step;   ///< The step whose stamp hashes it (later steps follow by the hash chain).
  OptionFieldInfo field;
};

/// Every key of every table, with its default, bounds and help (`merge23d process --help-config`).
std::vector<ProcessConfigField> ProcessConfigFields();

/// The parameters each step's stamp hashes ({step: JSON}), as read from `config` (empty: the
/// defaults). InvalidInput naming the file and field for a bad config.
StatusOr<Json> ProcessStepParameters(const std::filesystem::path& config);

/// Runs the chain. `progress(i, n, step)` is called as each step starts (may be empty).
ProcessResult RunProcess(const ProcessOptions& options,
                         const std::function<void(int, int, const std::string&)>& progress = {});

}  // namespace m23
