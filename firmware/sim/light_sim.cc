// light_sim.cc -- simavr host for the light controller firmware.
//
// Threading: the simulated core, its IRQ callbacks and the pty I/O all run on one simulation
// thread, so simavr is never entered concurrently. Other threads talk to it through a small
// command queue (SetXSync, Reset, SetLineNoise) and read the decoded state from atomics. The
// optional status socket has its own thread that only formats and forwards lines.
#include "firmware/sim/light_sim.h"

#include <elf.h>
#include <fcntl.h>
#include <poll.h>
#include <pty.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <termios.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cinttypes>
#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <fstream>
#include <mutex>
#include <random>
#include <thread>
#include <utility>
#include <vector>

extern "C" {
#include "avr_ioport.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_cycle_timers.h"
#include "sim_elf.h"
#include "sim_io.h"
#include "sim_irq.h"
#include "sim_time.h"
}

#include "firmware/pins.h"

namespace m23::firmware {
namespace {

// ---- RAII for the C handles ----------------------------------------------------------------

class UniqueFd {
 public:
  UniqueFd() = default;
  explicit UniqueFd(int fd) : fd_(fd) {}
  ~UniqueFd() { Reset(); }
  UniqueFd(UniqueFd&& o) noexcept : fd_(std::exchange(o.fd_, -1)) {}
  UniqueFd& operator=(UniqueFd&& o) noexcept {
    if (this != &o) {
      Reset();
      fd_ = std::exchange(o.fd_, -1);
    }
    return *this;
  }
  UniqueFd(const UniqueFd&) = delete;
  UniqueFd& operator=(const UniqueFd&) = delete;
  int get() const { return fd_; }
  bool valid() const { return fd_ >= 0; }
  void Reset() {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }

 private:
  int fd_ = -1;
};

struct AvrDeleter {
  void operator()(avr_t* avr) const {
    avr_terminate(avr);  // frees the core's flash, RAM and IO modules, not the avr_t itself
    std::free(avr);
  }
};
using AvrPtr = std::unique_ptr<avr_t, AvrDeleter>;

// Buffers that elf_read_firmware mallocs. Destroyed after the core (member order in Impl),
// which may keep pointers to the symbols for tracing.
struct ElfFirmware {
  elf_firmware_t fw{};
  ~ElfFirmware() {
    std::free(fw.flash);
    std::free(fw.eeprom);
    std::free(fw.fuse);
#if ELF_SYMBOLS
    for (uint32_t i = 0; fw.symbol && i < fw.symbolcount; ++i) std::free(fw.symbol[i]);
    std::free(fw.symbol);
#endif
  }
};

// simavr's ELF reader trusts the file (an x86 program or a truncated ELF crashes it): check the
// header says a 32-bit little-endian AVR ELF whose section and program tables lie inside the file.
// Empty if it does, else what is wrong.
std::string CheckAvrElf(const std::string& path) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) return "cannot open it";
  const auto size = static_cast<uint64_t>(in.tellg());
  Elf32_Ehdr h{};
  in.seekg(0);
  if (size < sizeof h || !in.read(reinterpret_cast<char*>(&h), sizeof h)) return "too short for an ELF header";
  if (std::memcmp(h.e_ident, ELFMAG, SELFMAG) != 0) return "not an ELF file";
  if (h.e_ident[EI_CLASS] != ELFCLASS32 || h.e_ident[EI_DATA] != ELFDATA2LSB) {
    return "not a 32-bit little-endian ELF (an AVR firmware is one)";
  }
  if (h.e_machine != EM_AVR) return "an ELF for machine " + std::to_string(h.e_machine) + ", not AVR (83)";
  const uint64_t sections_end = uint64_t{h.e_shoff} + uint64_t{h.e_shnum} * h.e_shentsize;
  const uint64_t programs_end = uint64_t{h.e_phoff} + uint64_t{h.e_phnum} * h.e_phentsize;
  if (h.e_shnum == 0 || h.e_shentsize != sizeof(Elf32_Shdr) || sections_end > size || h.e_shstrndx >= h.e_shnum) {
    return "its section table is missing or lies outside the file (truncated?)";
  }
  if (h.e_phnum > 0 && (h.e_phentsize != sizeof(Elf32_Phdr) || programs_end > size)) {
    return "its program table lies outside the file (truncated?)";
  }
  std::vector<Elf32_Shdr> sections(h.e_shnum);
  in.seekg(h.e_shoff);
  if (!in.read(reinterpret_cast<char*>(sections.data()),
               static_cast<std::streamsize>(sections.size() * sizeof(Elf32_Shdr)))) {
    return "its section table cannot be read";
  }
  for (const Elf32_Shdr& section : sections) {
    if (section.sh_type != SHT_NOBITS && uint64_t{section.sh_offset} + section.sh_size > size) {
      return "a section lies outside the file (truncated?)";
    }
  }
  return "";
}

std::string Errno(const std::string& what) {
  return what + ": " + std::strerror(errno);
}

bool SetNonBlocking(int fd) {
  const int flags = fcntl(fd, F_GETFL, 0);
  return flags >= 0 && fcntl(fd, F_SETFL, flags | O_NONBLOCK) == 0;
}

// simavr's logger is process-wide; levels are compared against each core's avr->log.
void SimavrLogger(avr_t* avr, const int level, const char* format, va_list ap) {
  const int threshold = avr ? static_cast<int>(avr->log) : static_cast<int>(LOG_ERROR);
  if (level > threshold) return;
  std::fprintf(stderr, "simavr: ");
  std::vfprintf(stderr, format, ap);
}

void InstallLoggerOnce() {
  static std::once_flag once;
  std::call_once(once, [] { avr_global_logger_set(SimavrLogger); });
}

// The cycle counter advances by whole sleep periods; our throttle makes them real time.
void NoSleep(avr_t*, avr_cycle_count_t) {}

bool IsPinEvent(SimEvent::Kind kind) {
  return kind != SimEvent::Kind::kUartRx && kind != SimEvent::Kind::kUartTx;
}

}  // namespace

// ---- options ---------------------------------------------------------------------------------

std::string LineNoise::Check(const std::string& name) const {
  if (!(flip_probability >= 0.0 && flip_probability <= 1.0)) {
    return name + ".flip_probability: must be in [0, 1], got " + std::to_string(flip_probability);
  }
  if (!(drop_probability >= 0.0 && drop_probability <= 1.0)) {
    return name + ".drop_probability: must be in [0, 1], got " + std::to_string(drop_probability);
  }
  return "";
}

std::string LightSimOptions::Check() const {
  if (firmware_elf.empty()) return "LightSimOptions.firmware_elf: required (path of the ELF)";
  if (mmcu.empty()) return "LightSimOptions.mmcu: required";
  if (frequency_hz < 1000000) {
    return "LightSimOptions.frequency_hz: must be >= 1000000, got " + std::to_string(frequency_hz);
  }
  if (!(speed == 0.0 || (speed >= 1e-3 && speed <= 1e3))) {
    return "LightSimOptions.speed: must be 0 (as fast as possible) or in [0.001, 1000], got " + std::to_string(speed);
  }
  if (quantum_us < 10 || quantum_us > 100000) {
    return "LightSimOptions.quantum_us: must be in [10, 100000], got " + std::to_string(quantum_us);
  }
  if (max_lag_us < quantum_us) {
    return "LightSimOptions.max_lag_us: must be >= quantum_us, got " + std::to_string(max_lag_us);
  }
  if (baud < 300 || baud > 2000000) {
    return "LightSimOptions.baud: must be in [300, 2000000], got " + std::to_string(baud);
  }
  if (chain_bits < 1 || chain_bits > 64) {
    return "LightSimOptions.chain_bits: must be in [1, 64], got " + std::to_string(chain_bits);
  }
  if (auto e = host_to_device.Check("LightSimOptions.host_to_device"); !e.empty()) return e;
  if (auto e = device_to_host.Check("LightSimOptions.device_to_host"); !e.empty()) return e;
  if (status_socket.size() >= sizeof(sockaddr_un{}.sun_path)) {
    return "LightSimOptions.status_socket: path longer than " + std::to_string(sizeof(sockaddr_un{}.sun_path) - 1) +
           " bytes";
  }
  if (max_tx_backlog < 64) {
    return "LightSimOptions.max_tx_backlog: must be >= 64, got " + std::to_string(max_tx_backlog);
  }
  if (stage_steps_per_rev < 8 || stage_steps_per_rev > 100000000) {
    return "LightSimOptions.stage_steps_per_rev: must be in [8, 1e8], got " + std::to_string(stage_steps_per_rev);
  }
  if (stage_home_window_steps < 1 || stage_home_window_steps >= stage_steps_per_rev) {
    return "LightSimOptions.stage_home_window_steps: must be in [1, stage_steps_per_rev), got " +
           std::to_string(stage_home_window_steps);
  }
  if (!(stage_max_step_rate >= 0)) {
    return "LightSimOptions.stage_max_step_rate: must be >= 0 (0: no lost steps), got " +
           std::to_string(stage_max_step_rate);
  }
  if (log_level < 0 || log_level > 5) {
    return "LightSimOptions.log_level: must be in [0, 5], got " + std::to_string(log_level);
  }
  return "";
}

std::string ToString(const SimEvent& e) {
  char buf[128];
  const auto t = static_cast<unsigned long long>(e.sim_time_ns);
  switch (e.kind) {
    case SimEvent::Kind::kLeds:
      std::snprintf(buf, sizeof buf, "sim_ns=%llu leds %d mask=0x%" PRIx64, t, e.value, e.lit_mask);
      break;
    case SimEvent::Kind::kFlash: std::snprintf(buf, sizeof buf, "sim_ns=%llu flash %d", t, e.value); break;
    case SimEvent::Kind::kShutter: std::snprintf(buf, sizeof buf, "sim_ns=%llu shutter %d", t, e.value); break;
    case SimEvent::Kind::kXSync: std::snprintf(buf, sizeof buf, "sim_ns=%llu xsync %d", t, e.value); break;
    case SimEvent::Kind::kReset: std::snprintf(buf, sizeof buf, "sim_ns=%llu reset", t); break;
    case SimEvent::Kind::kUartRx: std::snprintf(buf, sizeof buf, "sim_ns=%llu rx %02x", t, e.value); break;
    case SimEvent::Kind::kUartTx: std::snprintf(buf, sizeof buf, "sim_ns=%llu tx %02x", t, e.value); break;
    case SimEvent::Kind::kStopped: std::snprintf(buf, sizeof buf, "sim_ns=%llu stopped %d", t, e.value); break;
    case SimEvent::Kind::kStage: std::snprintf(buf, sizeof buf, "sim_ns=%llu stage %d", t, e.value); break;
  }
  return buf;
}

// ---- implementation ----------------------------------------------------------------------------

struct LightSim::Impl {
  LightSimOptions options;
  ElfFirmware elf;
  AvrPtr avr;
  UniqueFd pty_master;
  UniqueFd pty_slave;  // kept open so the master never sees EIO while no client is attached
  std::string pty_name;
  EventCallback callback;

  // Thread control.
  std::thread thread;
  std::atomic<bool> stop{false};
  std::atomic<bool> is_running{false};

  // Commands from other threads, applied at the next quantum.
  enum class CommandKind { kXSync, kReset, kNoise };
  struct Command {
    CommandKind kind;
    bool closed = false;
    LineNoise to_device, to_host;
  };
  std::mutex command_mutex;
  std::vector<Command> commands;

  // Published state.
  std::atomic<uint64_t> lit_mask{0};
  std::atomic<bool> flash{false};
  std::atomic<bool> shutter{false};
  std::atomic<bool> xsync_closed{false};
  std::atomic<uint64_t> sim_ns{0};
  std::atomic<int64_t> stage_steps{0};
  std::atomic<bool> stage_enabled{false};
  std::atomic<bool> home_closed{false};
  std::atomic<uint64_t> pin_event_seq{0};
  mutable std::mutex stats_mutex;
  LightSimStats stats;

  // Simulation-thread state.
  avr_irq_t* uart_in = nullptr;
  bool uart_xoff = false;
  std::deque<uint8_t> rx_queue;    // host -> firmware, waiting for the wire
  std::vector<uint8_t> tx_buffer;  // firmware -> host, waiting for the pty
  avr_cycle_count_t cycles_per_byte = 0;
  avr_cycle_count_t quantum_cycles = 0;
  LineNoise noise_to_device, noise_to_host;
  std::mt19937_64 rng;
  uint64_t sr = 0, latched = 0, chain_mask = ~0ull;
  bool prev_clock = false, prev_latch = false;
  uint8_t port_b = 0, ddr_b = 0, port_c = 0, ddr_c = 0, port_d = 0, ddr_d = 0;
  bool prev_step = false;
  bool stage_dirty = false;  // moved since the last kStage event
  uint64_t last_step_ns = 0, last_stage_emit_ns = 0;
  bool any_step = false;
  bool at_zero = false;
  avr_cycle_count_t base_cycle = 0;
  std::chrono::steady_clock::time_point base_wall;
  bool status_dirty = false;

  // Status socket.
  UniqueFd listen_fd;
  UniqueFd wake_read, wake_write;
  std::thread socket_thread;
  std::mutex socket_mutex;
  std::deque<std::string> socket_lines;

  // ---- setup ----
  std::string Load();
  std::string OpenPty();
  std::string OpenSocket();
  void HookIrqs();

  // ---- simulation thread ----
  void Run();
  void Poll();
  void Throttle();
  void OnReset();
  void RefreshPorts();
  void DecodeSr();
  void DecodeTriggers();
  void DecodeStage();
  void ApplyHomeSwitch();
  void ApplyXSync(bool closed);
  void Emit(SimEvent::Kind kind, int value, uint64_t mask = 0);
  bool Noise(const LineNoise& noise, uint8_t* byte);
  void FlushTx();
  void WriteStatusFile();
  std::string StateLine() const;
  uint64_t NowNs() const { return avr_cycles_to_nsec(avr.get(), avr->cycle); }

  // ---- socket thread ----
  void SocketLoop();

  // ---- simavr callbacks ----
  static void OnPortIrq(avr_irq_t* irq, uint32_t value, void* param);
  static void OnDdrIrq(avr_irq_t* irq, uint32_t value, void* param);
  static void OnUartOut(avr_irq_t* irq, uint32_t value, void* param);
  static void OnUartXon(avr_irq_t* irq, uint32_t value, void* param);
  static void OnUartXoff(avr_irq_t* irq, uint32_t value, void* param);
  static avr_cycle_count_t RxTimer(avr_t* avr, avr_cycle_count_t when, void* param);
};

std::string LightSim::Impl::Load() {
  InstallLoggerOnce();
  if (access(options.firmware_elf.c_str(), R_OK) != 0) {
    return Errno("LightSimOptions.firmware_elf: cannot read '" + options.firmware_elf + "'");
  }
  if (const std::string bad = CheckAvrElf(options.firmware_elf); !bad.empty()) {
    return "LightSimOptions.firmware_elf: '" + options.firmware_elf + "' is not an AVR firmware: " + bad;
  }
  if (elf_read_firmware(options.firmware_elf.c_str(), &elf.fw) != 0) {
    return "LightSimOptions.firmware_elf: '" + options.firmware_elf + "' is not a loadable AVR ELF";
  }
  // The firmware carries no simavr .mmcu section: core and clock come from the options.
  std::snprintf(elf.fw.mmcu, sizeof elf.fw.mmcu, "%s", options.mmcu.c_str());
  elf.fw.frequency = options.frequency_hz;
  avr.reset(avr_make_mcu_by_name(elf.fw.mmcu));
  if (!avr) return "LightSimOptions.mmcu: simavr does not know '" + options.mmcu + "'";
  avr->log = options.log_level;
  avr_init(avr.get());
  avr->log = options.log_level;
  avr_load_firmware(avr.get(), &elf.fw);
  avr->frequency = options.frequency_hz;
  avr->sleep = NoSleep;
  // No console echo and no usleep() in the UART model: the pty and our throttle replace them.
  uint32_t flags = 0;
  avr_ioctl(avr.get(), AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
  cycles_per_byte = static_cast<avr_cycle_count_t>(options.frequency_hz) * 10 / options.baud;
  quantum_cycles = avr_usec_to_cycles(avr.get(), options.quantum_us);
  chain_mask = options.chain_bits == 64 ? ~0ull : ((1ull << options.chain_bits) - 1);
  noise_to_device = options.host_to_device;
  noise_to_host = options.device_to_host;
  rng.seed(options.noise_seed);
  stage_steps.store(options.stage_start_steps);
  HookIrqs();
  return "";
}

std::string LightSim::Impl::OpenPty() {
  int master = -1, slave = -1;
  char name[256] = {0};
  if (openpty(&master, &slave, name, nullptr, nullptr) != 0) return Errno("openpty");
  pty_master = UniqueFd(master);
  pty_slave = UniqueFd(slave);
  pty_name = name;
  termios tio{};
  if (tcgetattr(slave, &tio) != 0) return Errno("tcgetattr(" + pty_name + ")");
  cfmakeraw(&tio);
  cfsetispeed(&tio, B115200);
  cfsetospeed(&tio, B115200);
  if (tcsetattr(slave, TCSANOW, &tio) != 0) return Errno("tcsetattr(" + pty_name + ")");
  if (!SetNonBlocking(master)) return Errno("fcntl(pty master, O_NONBLOCK)");
  fcntl(master, F_SETFD, FD_CLOEXEC);
  fcntl(slave, F_SETFD, FD_CLOEXEC);
  return "";
}

std::string LightSim::Impl::OpenSocket() {
  if (options.status_socket.empty()) return "";
  int fds[2];
  if (pipe(fds) != 0) return Errno("pipe");
  wake_read = UniqueFd(fds[0]);
  wake_write = UniqueFd(fds[1]);
  SetNonBlocking(fds[0]);
  SetNonBlocking(fds[1]);
  listen_fd = UniqueFd(socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0));
  if (!listen_fd.valid()) return Errno("socket(AF_UNIX)");
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::snprintf(addr.sun_path, sizeof addr.sun_path, "%s", options.status_socket.c_str());
  unlink(options.status_socket.c_str());  // a stale socket of a previous run
  if (bind(listen_fd.get(), reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    return Errno("LightSimOptions.status_socket: bind('" + options.status_socket + "')");
  }
  if (listen(listen_fd.get(), 8) != 0) return Errno("listen(" + options.status_socket + ")");
  SetNonBlocking(listen_fd.get());
  return "";
}

void LightSim::Impl::HookIrqs() {
  avr_t* a = avr.get();
  for (char port : {PINS_SR_PORT_NAME, PINS_STAGE_PORT_NAME, PINS_TRIG_PORT_NAME}) {
    avr_irq_register_notify(avr_io_getirq(a, AVR_IOCTL_IOPORT_GETIRQ(port), IOPORT_IRQ_REG_PORT), OnPortIrq, this);
    avr_irq_register_notify(avr_io_getirq(a, AVR_IOCTL_IOPORT_GETIRQ(port), IOPORT_IRQ_DIRECTION_ALL), OnDdrIrq, this);
    for (int bit = 0; bit < 8; ++bit) {
      avr_irq_register_notify(avr_io_getirq(a, AVR_IOCTL_IOPORT_GETIRQ(port), bit), OnPortIrq, this);
    }
  }
  uart_in = avr_io_getirq(a, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
  avr_irq_register_notify(avr_io_getirq(a, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), OnUartOut, this);
  avr_irq_register_notify(avr_io_getirq(a, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON), OnUartXon, this);
  avr_irq_register_notify(avr_io_getirq(a, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF), OnUartXoff, this);
}

// ---- pins --------------------------------------------------------------------------------------

void LightSim::Impl::RefreshPorts() {
  avr_ioport_state_t state{};
  if (avr_ioctl(avr.get(), AVR_IOCTL_IOPORT_GETSTATE(PINS_SR_PORT_NAME), &state) == 0) {
    port_b = static_cast<uint8_t>(state.port);
    ddr_b = static_cast<uint8_t>(state.ddr);
  }
  if (avr_ioctl(avr.get(), AVR_IOCTL_IOPORT_GETSTATE(PINS_TRIG_PORT_NAME), &state) == 0) {
    port_d = static_cast<uint8_t>(state.port);
    ddr_d = static_cast<uint8_t>(state.ddr);
  }
  if (avr_ioctl(avr.get(), AVR_IOCTL_IOPORT_GETSTATE(PINS_STAGE_PORT_NAME), &state) == 0) {
    port_c = static_cast<uint8_t>(state.port);
    ddr_c = static_cast<uint8_t>(state.ddr);
  }
}

namespace {
// Level of a pin as the outside world sees it: driven if it is an output, else the board's
// resistor (pins.h: pull-ups on /OE and /SRCLR, pull-downs on flash, shutter, clock, latch, data).
bool Level(uint8_t port, uint8_t ddr, int bit, bool resistor_high) {
  return (ddr >> bit) & 1 ? ((port >> bit) & 1) != 0 : resistor_high;
}
}  // namespace

void LightSim::Impl::DecodeSr() {
  const bool oe_high = Level(port_b, ddr_b, PINS_SR_OE_BIT, true);
  const bool clr_high = Level(port_b, ddr_b, PINS_SR_CLR_BIT, true);
  const bool clock = Level(port_b, ddr_b, PINS_SR_CLOCK_BIT, false);
  const bool latch = Level(port_b, ddr_b, PINS_SR_LATCH_BIT, false);
  const bool data = Level(port_b, ddr_b, PINS_SR_DATA_BIT, false);
  // 74HC595: /SRCLR overrides the shift clock; RCLK copies the shift stages on its rising edge.
  if (!clr_high) {
    sr = 0;
  } else if (clock && !prev_clock) {
    sr = ((sr << 1) | (data ? 1u : 0u)) & chain_mask;
  }
  if (latch && !prev_latch) latched = sr;
  prev_clock = clock;
  prev_latch = latch;
  const uint64_t lit = oe_high ? 0 : latched;
  if (lit != lit_mask.load(std::memory_order_relaxed)) {
    lit_mask.store(lit);
    int channel = -1;
    if (lit != 0) channel = (lit & (lit - 1)) ? -2 : __builtin_ctzll(lit);
    Emit(SimEvent::Kind::kLeds, channel, lit);
  }
}

void LightSim::Impl::DecodeTriggers() {
  const bool f = Level(port_d, ddr_d, PINS_FLASH_BIT, false);
  const bool s = Level(port_d, ddr_d, PINS_SHUTTER_BIT, false);
  if (f != flash.load(std::memory_order_relaxed)) {
    flash.store(f);
    Emit(SimEvent::Kind::kFlash, f ? 1 : 0);
  }
  if (s != shutter.load(std::memory_order_relaxed)) {
    shutter.store(s);
    Emit(SimEvent::Kind::kShutter, s ? 1 : 0);
  }
}

// The stepper driver takes a step on each rising STEP edge while /ENABLE is low (pull-up: off
// while the pin floats), in the direction DIR says (pull-down: negative); the home switch follows
// the position.
void LightSim::Impl::DecodeStage() {
  const bool enabled = !Level(port_c, ddr_c, PINS_STAGE_ENABLE_BIT, true);
  const bool step = Level(port_c, ddr_c, PINS_STAGE_STEP_BIT, false);
  const bool positive = Level(port_c, ddr_c, PINS_STAGE_DIR_BIT, false);
  if (enabled != stage_enabled.load(std::memory_order_relaxed)) {
    stage_enabled.store(enabled);
    stage_dirty = true;
  }
  const bool rising = step && !prev_step;
  prev_step = step;
  if (!rising || !enabled) return;
  const uint64_t now = NowNs();
  const bool lost = options.stage_max_step_rate > 0 && any_step &&
                    static_cast<double>(now - last_step_ns) < 1e9 / options.stage_max_step_rate;
  any_step = true;
  last_step_ns = now;
  {
    std::lock_guard<std::mutex> lock(stats_mutex);
    ++stats.stage_steps;
    if (lost) ++stats.stage_lost_steps;
  }
  if (lost) return;
  stage_steps.fetch_add(positive ? 1 : -1);
  stage_dirty = true;
  ApplyHomeSwitch();
  if (now - last_stage_emit_ns >= 20000000ull) {
    last_stage_emit_ns = now;
    stage_dirty = false;
    Emit(SimEvent::Kind::kStage, static_cast<int>(stage_steps.load()));
  }
}

void LightSim::Impl::ApplyHomeSwitch() {
  const int64_t n = options.stage_steps_per_rev;
  const int64_t in_turn = ((stage_steps.load() % n) + n) % n;
  const bool closed = in_turn == 0 || in_turn > n - options.stage_home_window_steps;
  if (closed == home_closed.load(std::memory_order_relaxed) && any_step) return;
  home_closed.store(closed);
  // The switch pulls the pin to ground; open, the pin follows the firmware's pull-up.
  const uint8_t level = closed ? 0 : 1;
  avr_ioport_external_t ext{};
  ext.name = PINS_STAGE_PORT_NAME;
  ext.mask = 1u << PINS_STAGE_HOME_BIT;
  ext.value = static_cast<uint8_t>(level << PINS_STAGE_HOME_BIT);
  avr_ioctl(avr.get(), AVR_IOCTL_IOPORT_SET_EXTERNAL(PINS_STAGE_PORT_NAME), &ext);
  avr_raise_irq(avr_io_getirq(avr.get(), AVR_IOCTL_IOPORT_GETIRQ(PINS_STAGE_PORT_NAME), PINS_STAGE_HOME_BIT), level);
}

void LightSim::Impl::OnPortIrq(avr_irq_t*, uint32_t, void* param) {
  auto* self = static_cast<Impl*>(param);
  self->RefreshPorts();
  self->DecodeSr();
  self->DecodeTriggers();
  self->DecodeStage();
}

void LightSim::Impl::OnDdrIrq(avr_irq_t* irq, uint32_t value, void* param) {
  // Raised before the register is written: take the new direction from the IRQ value.
  auto* self = static_cast<Impl*>(param);
  self->RefreshPorts();
  avr_irq_t* b = avr_io_getirq(self->avr.get(), AVR_IOCTL_IOPORT_GETIRQ(PINS_SR_PORT_NAME), IOPORT_IRQ_DIRECTION_ALL);
  avr_irq_t* c =
      avr_io_getirq(self->avr.get(), AVR_IOCTL_IOPORT_GETIRQ(PINS_STAGE_PORT_NAME), IOPORT_IRQ_DIRECTION_ALL);
  if (irq == b) {
    self->ddr_b = static_cast<uint8_t>(value);
  } else if (irq == c) {
    self->ddr_c = static_cast<uint8_t>(value);
  } else {
    self->ddr_d = static_cast<uint8_t>(value);
  }
  self->DecodeSr();
  self->DecodeTriggers();
  self->DecodeStage();
}

void LightSim::Impl::ApplyXSync(bool closed) {
  // The contact pulls the pin to ground; open, the pin follows the pull-up. Declared as an
  // external level so that later PORTD writes (the firmware's pull-up) do not override it.
  const uint8_t level = closed ? 0 : 1;
  avr_ioport_external_t ext{};
  ext.name = PINS_TRIG_PORT_NAME;
  ext.mask = 1u << PINS_SYNC_BIT;
  ext.value = static_cast<uint8_t>(level << PINS_SYNC_BIT);
  avr_ioctl(avr.get(), AVR_IOCTL_IOPORT_SET_EXTERNAL(PINS_TRIG_PORT_NAME), &ext);
  avr_raise_irq(avr_io_getirq(avr.get(), AVR_IOCTL_IOPORT_GETIRQ(PINS_TRIG_PORT_NAME), PINS_SYNC_BIT), level);
  if (closed != xsync_closed.load()) {
    xsync_closed.store(closed);
    Emit(SimEvent::Kind::kXSync, closed ? 1 : 0);
  }
}

void LightSim::Impl::OnReset() {
  {
    std::lock_guard<std::mutex> lock(stats_mutex);
    ++stats.resets;
  }
  sr = latched = 0;
  prev_clock = prev_latch = false;
  prev_step = false;
  uart_xoff = false;
  RefreshPorts();
  Emit(SimEvent::Kind::kReset, 0);
  DecodeSr();
  DecodeTriggers();
  // avr_reset cleared the PIN registers; the IRQ filter would swallow an unchanged level, so
  // toggle the X-sync pin to write it back (INT0 is disabled at reset, nothing fires).
  avr_irq_t* sync = avr_io_getirq(avr.get(), AVR_IOCTL_IOPORT_GETIRQ(PINS_TRIG_PORT_NAME), PINS_SYNC_BIT);
  const uint32_t level = xsync_closed.load() ? 0 : 1;
  avr_raise_irq(sync, level ^ 1u);
  ApplyXSync(xsync_closed.load());
  // The same for the home switch (the turntable does not move with a reset).
  const int home = PINS_STAGE_HOME_BIT;
  avr_raise_irq(avr_io_getirq(avr.get(), AVR_IOCTL_IOPORT_GETIRQ(PINS_STAGE_PORT_NAME), home),
                home_closed.load() ? 1 : 0);
  const bool any = any_step;
  any_step = false;  // forces ApplyHomeSwitch to write the level
  ApplyHomeSwitch();
  any_step = any;
  DecodeStage();
}

// ---- UART ----------------------------------------------------------------------------------------

bool LightSim::Impl::Noise(const LineNoise& noise, uint8_t* byte) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  if (noise.drop_probability > 0 && u(rng) < noise.drop_probability) {
    std::lock_guard<std::mutex> lock(stats_mutex);
    ++stats.noise_dropped;
    return false;
  }
  if (noise.flip_probability > 0 && u(rng) < noise.flip_probability) {
    *byte ^= static_cast<uint8_t>(1u << std::uniform_int_distribution<int>(0, 7)(rng));
    std::lock_guard<std::mutex> lock(stats_mutex);
    ++stats.noise_flipped;
  }
  return true;
}

void LightSim::Impl::OnUartOut(avr_irq_t*, uint32_t value, void* param) {
  auto* self = static_cast<Impl*>(param);
  uint8_t byte = static_cast<uint8_t>(value);
  {
    std::lock_guard<std::mutex> lock(self->stats_mutex);
    ++self->stats.bytes_to_host;
  }
  self->Emit(SimEvent::Kind::kUartTx, byte);
  if (self->Noise(self->noise_to_host, &byte)) self->tx_buffer.push_back(byte);
}

void LightSim::Impl::OnUartXon(avr_irq_t*, uint32_t value, void* param) {
  if (value) static_cast<Impl*>(param)->uart_xoff = false;
}

void LightSim::Impl::OnUartXoff(avr_irq_t*, uint32_t value, void* param) {
  static_cast<Impl*>(param)->uart_xoff = value != 0;
}

avr_cycle_count_t LightSim::Impl::RxTimer(avr_t*, avr_cycle_count_t when, void* param) {
  // One byte per byte-time, as a real wire would deliver them.
  auto* self = static_cast<Impl*>(param);
  if (self->rx_queue.empty()) return 0;
  if (!self->uart_xoff) {
    const uint8_t byte = self->rx_queue.front();
    self->rx_queue.pop_front();
    avr_raise_irq(self->uart_in, byte);
    {
      std::lock_guard<std::mutex> lock(self->stats_mutex);
      ++self->stats.bytes_to_device;
    }
    self->Emit(SimEvent::Kind::kUartRx, byte);
  }
  return self->rx_queue.empty() ? 0 : when + self->cycles_per_byte;
}

void LightSim::Impl::FlushTx() {
  size_t done = 0;
  while (done < tx_buffer.size()) {
    const ssize_t n = write(pty_master.get(), tx_buffer.data() + done, tx_buffer.size() - done);
    if (n <= 0) break;  // EAGAIN: nobody reads; keep the bytes
    done += static_cast<size_t>(n);
  }
  tx_buffer.erase(tx_buffer.begin(), tx_buffer.begin() + static_cast<std::ptrdiff_t>(done));
  if (tx_buffer.size() > options.max_tx_backlog) {
    const size_t excess = tx_buffer.size() - options.max_tx_backlog;
    tx_buffer.erase(tx_buffer.begin(), tx_buffer.begin() + static_cast<std::ptrdiff_t>(excess));
    std::lock_guard<std::mutex> lock(stats_mutex);
    stats.tx_backlog_dropped += excess;
  }
}

// ---- events and status ---------------------------------------------------------------------------

void LightSim::Impl::Emit(SimEvent::Kind kind, int value, uint64_t mask) {
  SimEvent e;
  e.kind = kind;
  e.value = value;
  e.lit_mask = mask;
  e.sim_time_ns = NowNs();
  e.wall_time = std::chrono::steady_clock::now();
  if (IsPinEvent(kind)) {
    pin_event_seq.fetch_add(1);
    status_dirty = true;
    if (listen_fd.valid()) {
      {
        std::lock_guard<std::mutex> lock(socket_mutex);
        socket_lines.push_back(ToString(e) + "\n");
      }
      const char c = 'e';
      (void)!write(wake_write.get(), &c, 1);
    }
  }
  if (callback) callback(e);
}

std::string LightSim::Impl::StateLine() const {
  const uint64_t mask = lit_mask.load();
  int channel = -1;
  if (mask != 0) channel = (mask & (mask - 1)) ? -2 : __builtin_ctzll(mask);
  char buf[224];
  std::snprintf(buf, sizeof buf,
                "led=%d mask=0x%" PRIx64
                " flash=%d shutter=%d xsync=%d stage=%lld stage_en=%d home=%d sim_ns=%llu seq=%llu",
                channel, mask, flash.load() ? 1 : 0, shutter.load() ? 1 : 0, xsync_closed.load() ? 1 : 0,
                static_cast<long long>(stage_steps.load()), stage_enabled.load() ? 1 : 0, home_closed.load() ? 1 : 0,
                static_cast<unsigned long long>(sim_ns.load()), static_cast<unsigned long long>(pin_event_seq.load()));
  return buf;
}

void LightSim::Impl::WriteStatusFile() {
  status_dirty = false;
  if (options.status_file.empty()) return;
  const std::string tmp = options.status_file + ".tmp";
  FILE* f = std::fopen(tmp.c_str(), "w");
  if (!f) return;
  const std::string line = StateLine() + "\n";
  const bool ok = std::fwrite(line.data(), 1, line.size(), f) == line.size();
  if (std::fclose(f) == 0 && ok) std::rename(tmp.c_str(), options.status_file.c_str());
}

// ---- the simulation thread -------------------------------------------------------------------------

void LightSim::Impl::Throttle() {
  if (options.speed <= 0) return;
  using namespace std::chrono;
  const double sim_s = static_cast<double>(avr->cycle - base_cycle) / static_cast<double>(options.frequency_hz);
  const auto target = base_wall + duration_cast<steady_clock::duration>(duration<double>(sim_s / options.speed));
  const auto now = steady_clock::now();
  if (target > now) {
    // In slices, so that Stop() is never kept waiting on a slow simulation.
    while (is_running.load() && steady_clock::now() < target)
      std::this_thread::sleep_until(std::min(target, steady_clock::now() + milliseconds(20)));
    return;
  }
  const int64_t lag_us = duration_cast<microseconds>(now - target).count();
  std::lock_guard<std::mutex> lock(stats_mutex);
  if (lag_us > stats.max_lag_us) stats.max_lag_us = lag_us;
  if (lag_us > static_cast<int64_t>(options.max_lag_us)) {
    base_wall = now;  // host was busy: do not run a burst of simulated time to catch up
    base_cycle = avr->cycle;
    ++stats.lag_rebases;
  }
}

void LightSim::Impl::Poll() {
  std::vector<Command> todo;
  {
    std::lock_guard<std::mutex> lock(command_mutex);
    todo.swap(commands);
  }
  for (const Command& c : todo) {
    switch (c.kind) {
      case CommandKind::kXSync: ApplyXSync(c.closed); break;
      case CommandKind::kReset: avr_reset(avr.get()); break;  // OnReset runs when pc hits 0
      case CommandKind::kNoise:
        noise_to_device = c.to_device;
        noise_to_host = c.to_host;
        break;
    }
  }
  uint8_t buf[512];
  for (;;) {
    const ssize_t n = read(pty_master.get(), buf, sizeof buf);
    if (n <= 0) break;
    for (ssize_t i = 0; i < n; ++i) {
      uint8_t byte = buf[i];
      if (Noise(noise_to_device, &byte)) rx_queue.push_back(byte);
    }
  }
  if (!rx_queue.empty() && avr_cycle_timer_status(avr.get(), RxTimer, this) == 0) {
    avr_cycle_timer_register(avr.get(), cycles_per_byte, RxTimer, this);
  }
  FlushTx();
  sim_ns.store(NowNs());
  {
    std::lock_guard<std::mutex> lock(stats_mutex);
    stats.cycles = avr->cycle;
    stats.sim_time_ns = NowNs();
  }
  if (stage_dirty && NowNs() - last_step_ns >= 1000000ull) {
    // The turntable has stopped (or was switched on or off): publish where it is.
    stage_dirty = false;
    last_stage_emit_ns = NowNs();
    Emit(SimEvent::Kind::kStage, static_cast<int>(stage_steps.load()));
  }
  if (status_dirty) WriteStatusFile();
  Throttle();
}

void LightSim::Impl::Run() {
  prctl(PR_SET_TIMERSLACK, 1000UL);  // 1 us: sleep_until() wakes on time
  base_wall = std::chrono::steady_clock::now();
  base_cycle = avr->cycle;
  avr_cycle_count_t next_poll = avr->cycle;
  while (!stop.load(std::memory_order_relaxed)) {
    if (avr->pc == 0) {
      if (!at_zero) OnReset();
      at_zero = true;
    } else {
      at_zero = false;
    }
    const int state = avr_run(avr.get());
    if (state == cpu_Done || state == cpu_Crashed) {
      Emit(SimEvent::Kind::kStopped, state);
      break;
    }
    if (avr->cycle >= next_poll) {
      Poll();
      next_poll = avr->cycle + quantum_cycles;
    }
  }
  FlushTx();
  is_running.store(false);
}

// ---- status socket -------------------------------------------------------------------------------

void LightSim::Impl::SocketLoop() {
  struct Client {
    UniqueFd fd;
    std::string in;
    bool watch = false;
  };
  std::vector<Client> clients;
  auto send_line = [](Client& c, const std::string& line) {
    // Lines are short; a client that cannot take one is too slow and is dropped.
    const ssize_t n = send(c.fd.get(), line.data(), line.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n != static_cast<ssize_t>(line.size())) c.fd.Reset();
  };
  while (!stop.load()) {
    std::vector<pollfd> fds;
    fds.push_back({listen_fd.get(), POLLIN, 0});
    fds.push_back({wake_read.get(), POLLIN, 0});
    for (auto& c : clients) fds.push_back({c.fd.get(), POLLIN, 0});
    if (poll(fds.data(), fds.size(), 100) < 0 && errno != EINTR) break;
    if (fds[0].revents & POLLIN) {
      const int fd = accept4(listen_fd.get(), nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
      if (fd >= 0) clients.push_back(Client{UniqueFd(fd), "", false});
    }
    if (fds[1].revents & POLLIN) {
      char drain[256];
      while (read(wake_read.get(), drain, sizeof drain) > 0) {
      }
    }
    std::deque<std::string> lines;
    {
      std::lock_guard<std::mutex> lock(socket_mutex);
      lines.swap(socket_lines);
    }
    for (size_t i = 0; i < clients.size() && i + 2 < fds.size(); ++i) {
      Client& c = clients[i];
      if (!(fds[i + 2].revents & (POLLIN | POLLHUP | POLLERR))) continue;
      char buf[256];
      const ssize_t n = read(c.fd.get(), buf, sizeof buf);
      if (n <= 0) {
        c.fd.Reset();
        continue;
      }
      c.in.append(buf, static_cast<size_t>(n));
      size_t eol;
      while (c.fd.valid() && (eol = c.in.find('\n')) != std::string::npos) {
        std::string cmd = c.in.substr(0, eol);
        c.in.erase(0, eol + 1);
        if (!cmd.empty() && cmd.back() == '\r') cmd.pop_back();
        if (cmd == "state") {
          send_line(c, StateLine() + "\n");
        } else if (cmd == "watch") {
          c.watch = true;
          send_line(c, StateLine() + "\n");
        } else if (cmd == "xsync 1" || cmd == "xsync 0") {
          std::lock_guard<std::mutex> lock(command_mutex);
          commands.push_back(Command{CommandKind::kXSync, cmd == "xsync 1", {}, {}});
          send_line(c, "ok\n");
        } else if (cmd == "reset") {
          std::lock_guard<std::mutex> lock(command_mutex);
          commands.push_back(Command{CommandKind::kReset, false, {}, {}});
          send_line(c, "ok\n");
        } else {
          send_line(c, "error unknown command '" + cmd + "' (state, watch, xsync 0|1, reset)\n");
        }
      }
    }
    for (auto& c : clients) {
      if (!c.watch) continue;
      for (const auto& line : lines) {
        if (!c.fd.valid()) break;
        send_line(c, line);
      }
    }
    std::erase_if(clients, [](const Client& c) { return !c.fd.valid(); });
  }
}

// ---- public API ------------------------------------------------------------------------------------

LightSim::LightSim(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

LightSim::~LightSim() {
  Stop();
  if (impl_ && !impl_->options.status_socket.empty() && impl_->listen_fd.valid()) {
    unlink(impl_->options.status_socket.c_str());
  }
}

std::unique_ptr<LightSim> LightSim::Create(const LightSimOptions& options, std::string* error) {
  auto fail = [error](const std::string& message) {
    if (error) *error = message;
    return std::unique_ptr<LightSim>();
  };
  if (auto e = options.Check(); !e.empty()) return fail(e);
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  if (auto e = impl->Load(); !e.empty()) return fail(e);
  if (auto e = impl->OpenPty(); !e.empty()) return fail(e);
  if (auto e = impl->OpenSocket(); !e.empty()) return fail(e);
  return std::unique_ptr<LightSim>(new LightSim(std::move(impl)));
}

void LightSim::SetEventCallback(EventCallback callback) {
  impl_->callback = std::move(callback);
}

void LightSim::Start() {
  if (impl_->is_running.load() || impl_->thread.joinable()) return;
  impl_->stop.store(false);
  impl_->is_running.store(true);
  impl_->thread = std::thread([this] { impl_->Run(); });
  if (impl_->listen_fd.valid()) impl_->socket_thread = std::thread([this] { impl_->SocketLoop(); });
}

void LightSim::Stop() {
  impl_->stop.store(true);
  if (impl_->thread.joinable()) impl_->thread.join();
  if (impl_->socket_thread.joinable()) impl_->socket_thread.join();
  impl_->is_running.store(false);
}

bool LightSim::running() const {
  return impl_->is_running.load();
}
const std::string& LightSim::pty_name() const {
  return impl_->pty_name;
}

int LightSim::LitChannel() const {
  const uint64_t mask = impl_->lit_mask.load();
  if (mask == 0) return -1;
  return (mask & (mask - 1)) ? -2 : __builtin_ctzll(mask);
}

uint64_t LightSim::LitMask() const {
  return impl_->lit_mask.load();
}
bool LightSim::flash_on() const {
  return impl_->flash.load();
}
bool LightSim::shutter_on() const {
  return impl_->shutter.load();
}
int64_t LightSim::StageSteps() const {
  return impl_->stage_steps.load();
}
bool LightSim::stage_enabled() const {
  return impl_->stage_enabled.load();
}
bool LightSim::home_switch_closed() const {
  return impl_->home_closed.load();
}
uint64_t LightSim::SimTimeNs() const {
  return impl_->sim_ns.load();
}
std::string LightSim::StateLine() const {
  return impl_->StateLine();
}

LightSimStats LightSim::Stats() const {
  std::lock_guard<std::mutex> lock(impl_->stats_mutex);
  return impl_->stats;
}

void LightSim::SetXSync(bool closed) {
  std::lock_guard<std::mutex> lock(impl_->command_mutex);
  impl_->commands.push_back(Impl::Command{Impl::CommandKind::kXSync, closed, {}, {}});
}

void LightSim::Reset() {
  std::lock_guard<std::mutex> lock(impl_->command_mutex);
  impl_->commands.push_back(Impl::Command{Impl::CommandKind::kReset, false, {}, {}});
}

void LightSim::SetLineNoise(const LineNoise& host_to_device, const LineNoise& device_to_host) {
  std::lock_guard<std::mutex> lock(impl_->command_mutex);
  impl_->commands.push_back(Impl::Command{Impl::CommandKind::kNoise, false, host_to_device, device_to_host});
}

}  // namespace m23::firmware
