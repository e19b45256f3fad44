// light_sim.h -- the light controller's real firmware ELF running in simavr, for tests and the
// virtual rig.
//
// LightSim loads the ELF into a simulated ATmega328P, runs it on its own thread throttled to
// wall-clock time, connects its UART to a pseudo-terminal it creates itself (openpty; the slave's
// name is pty_name(), so several simulators can run in parallel), and watches the pins: the
// 74HC595 chain (shift, latch, /SRCLR and /OE lines, decoded to "which channel is lit"), the
// flash and shutter outputs, and the turntable's stepper driver (STEP pulses counted in the DIR
// direction while /ENABLE is low, a home switch closed at the counted position 0; the turntable
// starts at `stage_start_steps`). Every change is reported as a SimEvent with its simulated and
// wall-clock time to a callback, and optionally to a status file and a Unix socket so that
// another process (the virtual camera) can ask which LED is lit now.
//
//   m23::firmware::LightSimOptions options;
//   options.firmware_elf = M23_FIRMWARE_ELF;
//   std::string error;
//   auto sim = m23::firmware::LightSim::Create(options, &error);   // nullptr + error on failure
//   sim->SetEventCallback([](const m23::firmware::SimEvent& e) { ... });
//   sim->Start();
//   int fd = open(sim->pty_name().c_str(), O_RDWR | O_NOCTTY);      // talk to the firmware
//
// No simavr type appears in this header: simavr is a private dependency of m23::firmware_sim.
#ifndef M23_FIRMWARE_SIM_LIGHT_SIM_H_
#define M23_FIRMWARE_SIM_LIGHT_SIM_H_

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

namespace m23::firmware {

// Noise injected on one direction of the simulated serial line, per byte.
struct LineNoise {
  // Probability in [0, 1] that one random bit of a byte is inverted.
  double flip_probability = 0.0;
  // Probability in [0, 1] that a byte is lost.
  double drop_probability = 0.0;

  // Empty if valid, else a message naming the field (prefixed with `name`).
  std::string Check(const std::string& name) const;
};

struct LightSimOptions {
  // Path of the firmware ELF to run. Required; the build's is M23_FIRMWARE_ELF.
  std::string firmware_elf;
  // simavr core name.
  std::string mmcu = "atmega328p";
  // Core clock, Hz (the firmware is built for 16 MHz).
  uint32_t frequency_hz = 16000000;
  // Simulated seconds per wall-clock second: 1 = real time, 0 = as fast as possible.
  double speed = 1.0;
  // Simulated time between polls of the pty, command queue and throttle, microseconds. Sets the
  // resolution of wall-clock timestamps and of SetXSync().
  uint32_t quantum_us = 100;
  // If the simulation falls behind the wall clock by more than this (host too busy), it is
  // rebased instead of catching up in a burst, microseconds. Counted in LightSimStats.
  uint32_t max_lag_us = 20000;
  // Baud rate at which host bytes are fed to the simulated UART (10 bits per byte).
  uint32_t baud = 115200;
  // Length of the 74HC595 chain that is decoded, bits (8 per register), 1..64.
  int chain_bits = 64;
  // Noise on the bytes the host sends to the firmware.
  LineNoise host_to_device;
  // Noise on the bytes the firmware sends to the host.
  LineNoise device_to_host;
  // Seed of the noise generator (runs are reproducible for a given seed and byte stream).
  uint64_t noise_seed = 1;
  // If not empty: a file rewritten atomically (write + rename) with one state line after every
  // change, e.g. "led=5 mask=0x20 flash=0 shutter=0 xsync=0 sim_ns=123 seq=7".
  std::string status_file;
  // If not empty: path of a Unix stream socket. A client sends "state\n" to get the state line,
  // or "watch\n" to receive one line per SimEvent from then on.
  std::string status_socket;
  // The turntable: motor steps per turn (the home switch is at 0 of every turn).
  int64_t stage_steps_per_rev = 3200;
  // Where the turntable stands when the simulation starts, steps from the home switch.
  int64_t stage_start_steps = 1000;
  // The home switch is closed at position 0 and this many steps below it (>= 1), modulo a turn.
  int stage_home_window_steps = 16;
  // The motor's pull-out rate: a step sooner than 1/this seconds after the previous one is lost
  // (the rotor slips), steps/s; 0: no step is ever lost.
  double stage_max_step_rate = 0;
  // Bytes kept for the pty while nobody reads it; beyond that the oldest are dropped and counted
  // (LightSimStats::tx_backlog_dropped), never silently.
  size_t max_tx_backlog = 65536;
  // simavr log level: 0 silent, 1 output, 2 errors, 3 warnings, 4 trace (to stderr).
  int log_level = 2;

  // Empty if valid, else a message naming the first invalid field.
  std::string Check() const;
};

// One observed change.
struct SimEvent {
  enum class Kind {
    kLeds,     // lit channels changed: value = channel, -1 none, -2 several (a firmware bug)
    kFlash,    // flash output: value 1 high, 0 low
    kShutter,  // shutter output: value 1 high, 0 low
    kXSync,    // X-sync input driven by SetXSync: value 1 closed, 0 open
    kReset,    // the core restarted at address 0 (Reset(), watchdog or power-up)
    kUartRx,   // a byte was handed to the firmware's UART: value = byte
    kUartTx,   // the firmware sent a byte: value = byte
    kStopped,  // the core stopped (crash or sleep with interrupts off); the thread ends
    kStage,    // the turntable moved: value = its position, steps (at most every 20 ms while it
               // turns, and 1 ms after its last step)
  };
  Kind kind = Kind::kLeds;
  int value = 0;
  // kLeds: all lit channels, bit i = channel i.
  uint64_t lit_mask = 0;
  // Simulated time since Start(), nanoseconds (from the cycle counter).
  uint64_t sim_time_ns = 0;
  // Wall clock when the simulation thread observed it (at most one quantum late when throttled).
  std::chrono::steady_clock::time_point wall_time;
};

// "sim_ns=... leds 5 mask=0x20", "sim_ns=... flash 1", ...
std::string ToString(const SimEvent& event);

// Counters of a run.
struct LightSimStats {
  uint64_t cycles = 0;              // simulated core cycles
  uint64_t sim_time_ns = 0;         // simulated time
  uint64_t bytes_to_device = 0;     // bytes handed to the firmware UART (after noise)
  uint64_t bytes_to_host = 0;       // bytes the firmware sent (before noise)
  uint64_t noise_flipped = 0;       // bytes with a bit inverted by the noise options
  uint64_t noise_dropped = 0;       // bytes dropped by the noise options
  uint64_t tx_backlog_dropped = 0;  // bytes dropped because nobody read the pty
  uint64_t resets = 0;              // kReset events
  int64_t max_lag_us = 0;           // worst lag behind the wall clock seen
  uint64_t lag_rebases = 0;         // times the time base was moved because of lag
  uint64_t stage_steps = 0;         // step pulses the turntable took (either direction)
  uint64_t stage_lost_steps = 0;    // step pulses lost to stage_max_step_rate
};

class LightSim {
 public:
  using EventCallback = std::function<void(const SimEvent&)>;

  // Loads the ELF, creates the pty and the optional status outputs. Does not run yet.
  // Returns nullptr and sets *error (naming the option, file or call) on failure.
  static std::unique_ptr<LightSim> Create(const LightSimOptions& options, std::string* error);
  ~LightSim();  // stops the thread, closes the pty and sockets, frees the simulated core
  LightSim(const LightSim&) = delete;
  LightSim& operator=(const LightSim&) = delete;

  // Sets the callback for every SimEvent. Call before Start(); it runs on the simulation thread
  // and must return quickly (the simulated clock waits for it).
  void SetEventCallback(EventCallback callback);
  // Starts the simulation thread (the firmware boots). Idempotent.
  void Start();
  // Stops the simulation thread. Idempotent.
  void Stop();
  // True while the simulation thread runs.
  bool running() const;

  // Path of the pty slave the firmware's UART is connected to, e.g. "/dev/pts/7".
  const std::string& pty_name() const;
  // Lit channel now: 0..63, -1 none, -2 several.
  int LitChannel() const;
  // Lit channels now, bit i = channel i.
  uint64_t LitMask() const;
  // Flash / shutter output levels now.
  bool flash_on() const;
  bool shutter_on() const;
  // The turntable's position, steps from its home switch (what the pulses made of it).
  int64_t StageSteps() const;
  // Whether the stepper driver is enabled, and whether the home switch is closed, now.
  bool stage_enabled() const;
  bool home_switch_closed() const;
  // Simulated time now, nanoseconds.
  uint64_t SimTimeNs() const;
  // The current state line (same format as the status file).
  std::string StateLine() const;
  LightSimStats Stats() const;

  // Drives the X-sync input: closed = contact closed (pin pulled to ground). Applied at the next
  // quantum on the simulation thread.
  void SetXSync(bool closed);
  // Resets the simulated MCU (like the reset pin / DTR of an Arduino). EEPROM is kept.
  void Reset();
  // Changes the line noise from the next quantum on.
  void SetLineNoise(const LineNoise& host_to_device, const LineNoise& device_to_host);

 private:
  struct Impl;
  explicit LightSim(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace m23::firmware

#endif  // M23_FIRMWARE_SIM_LIGHT_SIM_H_
