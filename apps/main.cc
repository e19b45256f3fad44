// merge23d: from a lab rig to a detailed 3D model. One binary, one subcommand per job.
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <iostream>
#include <new>
#include <string>

#include "apps/command.h"
#include "core/logging.h"

namespace {

// The environment the merge is measured in, which only takes effect when a process starts (glibc
// reads its tunables, libgomp its settings, before main), so the binary starts itself again, once,
// with what is missing added: the same process (exec keeps the pid, the arguments, the environment
// and the open files). Where exec fails the process goes on as it is.
//
// - Large allocations on transparent huge pages: glibc's malloc.hugetlb tunable (glibc 2.35 and
//   later; Debian 12 has 2.36) advises every buffer malloc maps to the kernel, which then faults a
//   2 MB page where it faulted 512 small ones (what a small page's first touch costs on these
//   machines: core/large_mat.h, which does the same for the library's own large images wherever
//   it runs). The merge allocates and frees buffers of hundreds of megabytes at every step (the
//   blend's pixels and systems, the enhancement's factor): the 1,000,000-vertex merge spent a
//   fifth of its time faulting fresh pages in (docs/baselines.md, Scale). GLIBC_TUNABLES that
//   already names the tunable is left as it is; M23_HUGE_PAGES=0 keeps the default allocator.
// - OpenMP threads that sleep when idle (OMP_WAIT_POLICY=passive, unless set): CHOLMOD's
//   factorisation runs short OpenMP loops, and libgomp's threads spin after each, on the core
//   that the pipeline's other work (the low-band filter's factorisation, the first blend) runs on:
//   the 1,000,000-vertex merge 58.8 s to 56.6 s, its factorisations 3.45 s to 3.0 s.
constexpr char kHugePagesTunable[] = "glibc.malloc.hugetlb";

void RestartInTunedEnvironment(char** argv) {
  bool changed = false;
  const char* off = std::getenv("M23_HUGE_PAGES");
  const char* given = std::getenv("GLIBC_TUNABLES");
  const std::string before = given ? given : "";
  if (!(off && std::string(off) == "0") && before.find(kHugePagesTunable) == std::string::npos) {
    const std::string tunables = before + (before.empty() ? "" : ":") + kHugePagesTunable + "=1";
    if (setenv("GLIBC_TUNABLES", tunables.c_str(), 1) == 0) changed = true;
  }
  const bool wait_policy_given = std::getenv("OMP_WAIT_POLICY") != nullptr;
  if (!wait_policy_given && setenv("OMP_WAIT_POLICY", "passive", 1) == 0) changed = true;
  if (!changed) return;
  execv("/proc/self/exe", argv);
  // Still here: exec failed, and the process goes on in the environment it was given.
  if (given) {
    setenv("GLIBC_TUNABLES", before.c_str(), 1);
  } else {
    unsetenv("GLIBC_TUNABLES");
  }
  if (!wait_policy_given) unsetenv("OMP_WAIT_POLICY");
}

}  // namespace

int main(int argc, char** argv) {
  RestartInTunedEnvironment(argv);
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
  if (const char* tunables = std::getenv("GLIBC_TUNABLES");
      tunables && std::string(tunables).find(kHugePagesTunable) != std::string::npos) {
    m23::GetLogger("merge23d")
        ->debug("process {}: large allocations on transparent huge pages (GLIBC_TUNABLES={})", getpid(), tunables);
  }
  if (const char* policy = std::getenv("OMP_WAIT_POLICY")) {
    m23::GetLogger("merge23d")->debug("process {}: OMP_WAIT_POLICY={}", getpid(), policy);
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
