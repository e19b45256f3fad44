// A stand-in for `merge23d process` that obeys the processor contract of docs/service.md, for
// the service tests:
//
//   service_fake_processor process SESSION [--steps a,b,c] [--config FILE] --json
//
// Each step prints `progress: step <name> <i>/<n>` on stderr, sleeps `step_ms` and writes
// SESSION/processed/default/<name>.txt and steps/<name>.done (the step `report` also writes
// report/report.html, titled "fake report of SESSION", and the image it shows,
// report/img/enhanced_shaded.png); a re-run skips the steps already done (it resumes). At the end it writes
// metrics.json and prints the result JSON line on stdout. Every run appends `begin <pid> <ms>` and `end <pid> <ms>`
// (Unix time) to runs.txt there. The config's [fake] table: step_ms (default 80), fail_step (that step fails: exit 1),
// ignore_sigterm (bool).
#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/config.h"
#include "core/json.h"

namespace fs = std::filesystem;

namespace {

int64_t NowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

void AppendLine(const fs::path& file, const std::string& line) {
  std::ofstream(file, std::ios::app) << line << "\n";
}

int Usage(const std::string& why) {
  std::cerr << "fake processor: " << why << "\n";
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  if (args.size() < 2 || args[0] != "process") return Usage("expected: process SESSION [...] --json");
  const fs::path session = args[1];
  std::vector<std::string> steps = {"calibrate", "ps", "report"};
  std::string config_file;
  bool json = false;
  for (size_t i = 2; i < args.size(); ++i) {
    if (args[i] == "--json") {
      json = true;
    } else if (args[i] == "--steps" && i + 1 < args.size()) {
      steps.clear();
      std::istringstream list(args[++i]);
      for (std::string step; std::getline(list, step, ',');) steps.push_back(step);
    } else if (args[i] == "--config" && i + 1 < args.size()) {
      config_file = args[++i];
    } else {
      return Usage("unknown argument " + args[i]);
    }
  }
  if (!json) return Usage("--json is required");

  int step_ms = 80;
  std::string fail_step;
  bool ignore_sigterm = false;
  if (!config_file.empty()) {
    auto doc = m23::ConfigDocument::FromFile(config_file);
    if (!doc.ok()) return Usage(doc.status().ToString());
    m23::ConfigSection fake = (*doc)->Root().Section("fake");
    fake.Read("step_ms", &step_ms);
    fake.Read("fail_step", &fail_step);
    fake.Read("ignore_sigterm", &ignore_sigterm);
    if (const m23::Status finished = (*doc)->Finish(); !finished.ok()) return Usage(finished.ToString());
  }
  if (ignore_sigterm) ::signal(SIGTERM, SIG_IGN);

  const fs::path run_dir = session / "processed" / "default";
  fs::create_directories(run_dir / "steps");
  std::cerr << "fake processor pid " << ::getpid() << " session " << session.string() << std::endl;
  AppendLine(run_dir / "runs.txt", "begin " + std::to_string(::getpid()) + " " + std::to_string(NowMs()));

  int steps_run = 0, steps_skipped = 0;
  for (size_t i = 0; i < steps.size(); ++i) {
    const std::string& step = steps[i];
    std::cerr << "progress: step " << step << " " << i + 1 << "/" << steps.size() << std::endl;
    const fs::path done = run_dir / "steps" / (step + ".done");
    if (fs::exists(done)) {
      std::cerr << "step " << step << " already done, skipped" << std::endl;
      ++steps_skipped;
      continue;
    }
    for (int slept = 0; slept < step_ms; slept += 10) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    if (step == fail_step) {
      std::cerr << "step " << step << " failed (as the config asked)" << std::endl;
      const m23::Json result = {{"status", "failed"},
                                {"run_dir", fs::absolute(run_dir).string()},
                                {"steps", steps},
                                {"message", "step " + step + " failed"},
                                {"metrics", m23::Json::object()}};
      std::cout << result.dump() << std::endl;
      return 1;
    }
    std::ofstream(run_dir / (step + ".txt")) << "output of " << step << " for " << session.filename().string() << "\n";
    if (step == "report") {
      fs::create_directories(run_dir / "report" / "img");
      // A 1x1 PNG, what the status page shows as the session's thumbnail.
      static const unsigned char kPng[] = {
          0x89, 0x50, 0x4E, 0x47, 0x0D, 0x0A, 0x1A, 0x0A, 0x00, 0x00, 0x00, 0x0D, 0x49, 0x48, 0x44, 0x52, 0x00,
          0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x01, 0x08, 0x06, 0x00, 0x00, 0x00, 0x1F, 0x15, 0xC4, 0x89, 0x00,
          0x00, 0x00, 0x0A, 0x49, 0x44, 0x41, 0x54, 0x78, 0x9C, 0x63, 0x00, 0x01, 0x00, 0x00, 0x05, 0x00, 0x01,
          0x0D, 0x0A, 0x2D, 0xB4, 0x00, 0x00, 0x00, 0x00, 0x49, 0x45, 0x4E, 0x44, 0xAE, 0x42, 0x60, 0x82};
      std::ofstream(run_dir / "report" / "img" / "enhanced_shaded.png", std::ios::binary)
          .write(reinterpret_cast<const char*>(kPng), sizeof kPng);
      std::ofstream(run_dir / "report" / "report.html")
          << "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>fake report of " << session.filename().string()
          << "</title></head><body><img src=\"img/enhanced_shaded.png\" alt=\"enhanced\"></body></html>\n";
    }
    std::ofstream(done) << "done\n";
    ++steps_run;
  }
  const m23::Json metrics = {{"steps_run", steps_run}, {"steps_skipped", steps_skipped}};
  std::ofstream(run_dir / "metrics.json") << metrics.dump(2) << "\n";
  AppendLine(run_dir / "runs.txt", "end " + std::to_string(::getpid()) + " " + std::to_string(NowMs()));
  const m23::Json result = {
      {"status", "ok"}, {"run_dir", fs::absolute(run_dir).string()}, {"steps", steps}, {"metrics", metrics}};
  std::cout << result.dump() << std::endl;
  return 0;
}
