// sim_client.h -- test-side helpers for the firmware-in-the-loop tests: a raw termios client that
// speaks the light protocol over the simulator's pty (a stand-in until the real host driver
// exists in drivers/), and a thread-safe log of the simulator's events.
#ifndef M23_TESTS_FIRMWARE_SIM_CLIENT_H_
#define M23_TESTS_FIRMWARE_SIM_CLIENT_H_

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "firmware/protocol/protocol.h"
#include "firmware/sim/light_sim.h"

namespace m23::firmware::testing {

using Clock = std::chrono::steady_clock;
using Millis = std::chrono::milliseconds;

// A decoded reply or event (owns its payload).
struct Reply {
  uint8_t seq = 0;
  uint8_t type = 0;   // PROTO_TYPE_*
  uint8_t code = 0;   // command (ACK/ERROR) or event
  uint8_t error = 0;  // ERROR: proto_error_t
  std::vector<uint8_t> payload;
  Clock::time_point received;
  bool is_ack() const { return type == PROTO_TYPE_ACK; }
  bool is_error() const { return type == PROTO_TYPE_ERROR; }
  bool is_event() const { return type == PROTO_TYPE_EVENT; }
};

// Result of one request/response exchange.
struct Exchange {
  std::optional<Reply> reply;  // empty on timeout
  int attempts = 0;            // frames sent (1 + retries)
  int naks = 0;                // ERROR replies for frame-level errors that caused a retry
  Clock::time_point sent;      // when the first attempt was written
};

// Raw termios client on a serial device (here: the simulator's pty).
class RawSerialClient {
 public:
  // Opens the device in raw 8N1 mode. nullptr and *error on failure.
  static std::unique_ptr<RawSerialClient> Open(const std::string& path, std::string* error);
  ~RawSerialClient();
  RawSerialClient(const RawSerialClient&) = delete;
  RawSerialClient& operator=(const RawSerialClient&) = delete;

  // Writes raw bytes (no framing). Returns false on a write error.
  bool WriteRaw(const std::vector<uint8_t>& bytes);
  // Frames a request (CRC, COBS, delimiter) and writes it; returns the frame bytes written.
  std::vector<uint8_t> SendRequest(const proto_request_t& request);
  // Sends the real-time all-off sequence "00 FF".
  bool SendAllOffByte();
  // Next packet (reply or event) within timeout; frames with a bad CRC are counted and skipped.
  std::optional<Reply> ReadPacket(Millis timeout);
  // Sends request with a fresh sequence number (unless request.seq != 0) and waits for the
  // reply with that seq. Events arriving meanwhile go to events(). A frame-level ERROR (FRAME,
  // CRC, OVERSIZE, RX_OVERFLOW) or a timeout is retried, same seq and bytes, up to max_retries.
  Exchange Transact(proto_request_t request, Millis timeout = Millis(200), int max_retries = 0);
  // Next sequence number, 1..255.
  uint8_t NextSeq();
  // Discards pending input.
  void Flush();

  // Events received so far (BOOT, SAFETY_OFF, SYNC), in order.
  const std::vector<Reply>& events() const { return events_; }
  void ClearEvents() { events_.clear(); }
  // Waits for an event with the given code (looking at already received ones first).
  std::optional<Reply> WaitEvent(uint8_t event_code, Millis timeout);
  // Frames received with a bad CRC or bad COBS.
  int bad_frames() const { return bad_frames_; }

 private:
  explicit RawSerialClient(int fd) : fd_(fd) {}
  int fd_ = -1;
  std::vector<uint8_t> rx_;  // bytes of the frame being received
  std::vector<Reply> events_;
  size_t events_seen_ = 0;
  uint8_t seq_ = 0;
  int bad_frames_ = 0;
};

// Thread-safe record of every SimEvent, with waiting.
class EventLog {
 public:
  // The LightSim callback.
  void Add(const SimEvent& event);
  size_t size() const;
  // First event at index >= *from matching pred, waiting up to timeout. On success *from is set
  // past it.
  std::optional<SimEvent> WaitFor(const std::function<bool(const SimEvent&)>& pred, Millis timeout, size_t* from);
  std::vector<SimEvent> Snapshot() const;

 private:
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::vector<SimEvent> events_;
};

// A running simulator with an event log and a connected client.
struct SimRig {
  std::unique_ptr<LightSim> sim;
  EventLog log;
  std::unique_ptr<RawSerialClient> client;
  std::optional<Reply> boot;  // the BOOT event of the first start

  // Creates the simulator, connects the client, starts it and waits for the BOOT event.
  // Returns an empty string on success, else what failed.
  std::string Start(const LightSimOptions& options);
};

// Options for the tests: the build's firmware ELF (M23_FIRMWARE_ELF), real time.
LightSimOptions DefaultSimOptions();

// Predicates.
std::function<bool(const SimEvent&)> IsLeds(int channel);
std::function<bool(const SimEvent&)> IsKind(SimEvent::Kind kind, int value);

// Builders for requests.
proto_request_t Hello();
proto_request_t SetLed(uint8_t channel);
proto_request_t AllOff();
proto_request_t Arm(uint8_t channel);
proto_request_t Pulse(uint8_t output, uint16_t duration_ms);
proto_request_t Status(uint8_t flags = 0);
proto_request_t SettingsGet(uint8_t key, uint8_t index = 0);
proto_request_t SettingsSet(uint8_t key, uint8_t index, int32_t value);
proto_request_t SettingsSave();
proto_request_t ChannelStatus(uint8_t channel);
proto_request_t StageHome();
proto_request_t StageMove(int32_t target);
proto_request_t StageStatus();

// Milliseconds between two simulated timestamps (ns).
double SimMs(uint64_t from_ns, uint64_t to_ns);
// Milliseconds between two wall-clock points.
double WallMs(Clock::time_point from, Clock::time_point to);

}  // namespace m23::firmware::testing

#endif  // M23_TESTS_FIRMWARE_SIM_CLIENT_H_
