// merge23d: from a lab rig to a detailed 3D model. One binary, one subcommand per job.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <iostream>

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
    return app.exit(e);  // prints help or the usage error; 0 for --help, else CLI11's code
  }
  if (const m23::Status status = m23::SetLogLevel(log_level); !status.ok()) {
    std::cerr << "merge23d: " << status.message() << "\n";
    return 2;
  }
  const m23::Status status = run ? run() : m23::InvalidInput("no subcommand given");
  if (!status.ok()) {
    m23::GetLogger("merge23d")->error("{}", status.ToString());
    return m23::apps::ExitCodeFor(status);
  }
  return 0;
}
