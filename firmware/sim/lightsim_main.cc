// m23-lightsim -- runs the light controller firmware in simavr on a pty, for manual tests and the
// virtual rig. Prints "pty <path>" on the first stdout line, then (with --events) one line per
// pin event. Stops on SIGINT/SIGTERM.
#include <signal.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "firmware/sim/light_sim.h"

namespace {

void Usage(FILE* out) {
  std::fprintf(out,
               "usage: m23-lightsim [options]\n"
               "  --elf PATH            firmware ELF (default: the build's, %s)\n"
               "  --speed X             simulated s per wall s, 0 = unthrottled (default 1)\n"
               "  --status-file PATH    state line rewritten on every change\n"
               "  --status-socket PATH  Unix socket: state | watch | xsync 0|1 | reset\n"
               "  --rx-flip P --rx-drop P   noise on host->device bytes (probabilities)\n"
               "  --tx-flip P --tx-drop P   noise on device->host bytes\n"
               "  --seed N              noise seed (default 1)\n"
               "  --events              print every pin event on stdout\n"
               "  --log-level N         simavr log level 0..5 (default 2)\n",
               M23_FIRMWARE_ELF_DEFAULT);
}

bool ParseDouble(const char* s, double* v) {
  char* end = nullptr;
  *v = std::strtod(s, &end);
  return end && *end == '\0' && end != s;
}

}  // namespace

int main(int argc, char** argv) {
  m23::firmware::LightSimOptions options;
  options.firmware_elf = M23_FIRMWARE_ELF_DEFAULT;
  bool events = false;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&](const char* name) -> const char* {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "m23-lightsim: %s needs a value\n", name);
        std::exit(2);
      }
      return argv[++i];
    };
    auto number = [&](const char* name) {
      double v = 0;
      const char* s = value(name);
      if (!ParseDouble(s, &v)) {
        std::fprintf(stderr, "m23-lightsim: %s: '%s' is not a number\n", name, s);
        std::exit(2);
      }
      return v;
    };
    if (arg == "--elf")
      options.firmware_elf = value("--elf");
    else if (arg == "--speed")
      options.speed = number("--speed");
    else if (arg == "--status-file")
      options.status_file = value("--status-file");
    else if (arg == "--status-socket")
      options.status_socket = value("--status-socket");
    else if (arg == "--rx-flip")
      options.host_to_device.flip_probability = number("--rx-flip");
    else if (arg == "--rx-drop")
      options.host_to_device.drop_probability = number("--rx-drop");
    else if (arg == "--tx-flip")
      options.device_to_host.flip_probability = number("--tx-flip");
    else if (arg == "--tx-drop")
      options.device_to_host.drop_probability = number("--tx-drop");
    else if (arg == "--seed")
      options.noise_seed = static_cast<uint64_t>(number("--seed"));
    else if (arg == "--log-level")
      options.log_level = static_cast<int>(number("--log-level"));
    else if (arg == "--events")
      events = true;
    else if (arg == "--help" || arg == "-h") {
      Usage(stdout);
      return 0;
    } else {
      std::fprintf(stderr, "m23-lightsim: unknown option '%s'\n", arg.c_str());
      Usage(stderr);
      return 2;
    }
  }

  // Block the stop signals before any thread starts, then wait for them here.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGINT);
  sigaddset(&stop_signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);

  std::string error;
  auto sim = m23::firmware::LightSim::Create(options, &error);
  if (!sim) {
    std::fprintf(stderr, "m23-lightsim: %s\n", error.c_str());
    return 1;
  }
  if (events) {
    sim->SetEventCallback([](const m23::firmware::SimEvent& e) {
      if (e.kind == m23::firmware::SimEvent::Kind::kUartRx || e.kind == m23::firmware::SimEvent::Kind::kUartTx) {
        return;
      }
      std::printf("%s\n", m23::firmware::ToString(e).c_str());
      std::fflush(stdout);
    });
  }
  std::printf("pty %s\n", sim->pty_name().c_str());
  std::fflush(stdout);
  sim->Start();
  int sig = 0;
  sigwait(&stop_signals, &sig);
  sim->Stop();
  const auto stats = sim->Stats();
  std::fprintf(stderr,
               "m23-lightsim: stopped by signal %d after %.3f s simulated; max lag %lld us, "
               "%llu resets\n",
               sig, static_cast<double>(stats.sim_time_ns) * 1e-9, static_cast<long long>(stats.max_lag_us),
               static_cast<unsigned long long>(stats.resets));
  return 0;
}
