// merge23d: from a lab rig to a detailed 3D model. One binary, one subcommand per job.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>
#include <iostream>
#include <new>

#include "apps/command.h"
#include "core/logging.h"

int main(int argc, char** argv) {
  CLI::App app{"merge23d: capture, photometric stereo and Merge2-3D reconstruction"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("merge23d ") + M23_VERSION);
  std::string log_level = "info";
  app.add_option("--log-level", log_level, "trace, debug, info, warn, error or off")->capture_default_str();

  m23::apps::Runner run;
  m23::apps::RegisterSimulate(app, &run);
  m23::apps::RegisterEval(app, &run);
  m23::apps::RegisterBench(app, &run);
  m23::apps::RegisterPs(app, &run);
  m23::apps::RegisterCapture(app, &run);
  m23::apps::RegisterCalibrate(app, &run);
  m23::apps::RegisterProcess(app, &run);
  m23::apps::RegisterMerge(app, &run);
  m23::apps::RegisterRig(app, &run);
  m23::apps::RegisterServe(app, &run);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // Prints the help or the usage error. --help and --version are 0; every usage error (an
    // unknown flag, a missing or malformed value) is bad input: 2, as the README says, not
    // CLI11's own codes (105 to 115).
    return app.exit(e) == 0 ? 0 : 2;
  }
  if (const m23::Status status = m23::SetLogLevel(log_level); !status.ok()) {
    std::cerr << "merge23d: " << status.message() << "\n";
    return 2;
  }
  m23::Status status = m23::Status::Ok();
  try {
    status = run ? run() : m23::InvalidInput("no subcommand given");
  } catch (const std::bad_alloc&) {
    status = m23::Failed("out of memory (an input or a value too large for this machine?)");
  } catch (const std::exception& e) {
    // A library threw where our code did not expect it: a failure, reported, never a crash.
    status = m23::Failed(std::string("unexpected error: ") + e.what());
  }
  if (!status.ok()) {
    m23::GetLogger("merge23d")->error("{}", status.ToString());
    return m23::apps::ExitCodeFor(status);
  }
  return 0;
}
