#include "drivers/light/internal/serial_light_controller.h"

#include <fmt/format.h>

#include <atomic>
#include <condition_variable>
#include <mutex>
#include <thread>

#include "core/logging.h"
#include "firmware/protocol/protocol.h"

namespace m23 {
namespace {

using std::chrono::milliseconds;

struct Reply {
  uint8_t type = 0;
  uint8_t command = 0;
  uint8_t error = 0;
  std::vector<uint8_t> payload;
};

std::vector<std::string> FaultNames(uint16_t faults) {
  static const std::pair<uint16_t, const char*> kNames[] = {{PROTO_FAULT_COMMS_TIMEOUT, "comms timeout"},
                                                            {PROTO_FAULT_MAX_ON_TIME, "maximum on-time"},
                                                            {PROTO_FAULT_THERMAL, "thermal cut"},
                                                            {PROTO_FAULT_RX_OVERFLOW, "receive overflow"},
                                                            {PROTO_FAULT_FRAME_ERROR, "frame error"},
                                                            {PROTO_FAULT_SETTINGS_DEFAULTED, "settings defaulted"},
                                                            {PROTO_FAULT_WATCHDOG_RESET, "watchdog reset"},
                                                            {PROTO_FAULT_BROWNOUT_RESET, "brown-out reset"},
                                                            {PROTO_FAULT_STAGE_HOME, "stage homing failed"},
                                                            {PROTO_FAULT_STAGE_HALTED, "stage stopped short"}};
  std::vector<std::string> names;
  for (const auto& [bit, name] : kNames)
    if (faults & bit) names.emplace_back(name);
  return names;
}

// Errors the firmware reports about the frame itself: the request never ran, resend it.
bool IsTransmissionError(uint8_t error) {
  return error == PROTO_ERR_FRAME || error == PROTO_ERR_CRC || error == PROTO_ERR_OVERSIZE ||
         error == PROTO_ERR_RX_OVERFLOW;
}

class SerialLightController final : public LightController {
 public:
  SerialLightController(std::unique_ptr<SerialPort> port, const LightControllerOptions& options)
      : port_(std::move(port)), options_(options), log_(GetLogger("drivers")) {
    proto_deframer_init(&deframer_);
    info_.port = port_->name();
  }

  ~SerialLightController() override {
    {
      std::lock_guard lock(keepalive_mutex_);
      stop_ = true;
    }
    keepalive_cv_.notify_all();
    if (keepalive_.joinable()) keepalive_.join();
    // Leave the rig dark, whatever happened before.
    std::lock_guard lock(io_mutex_);
    const uint8_t rt_off[2] = {PROTO_DELIMITER, PROTO_RT_ALL_OFF};
    (void)port_->Write(rt_off, sizeof rt_off, Clock::now() + milliseconds(100));
  }

  Status Connect() {
    std::lock_guard lock(io_mutex_);
    if (options_.banner_timeout_ms > 0) WaitForBanner();
    M23_RETURN_IF_ERROR(port_->DiscardInput());
    proto_deframer_init(&deframer_);
    M23_RETURN_IF_ERROR(HelloLocked(/*first=*/true));
    if (options_.keepalive_ms > 0) keepalive_ = std::thread([this] { KeepAlive(); });
    return Status::Ok();
  }

  const LightControllerInfo& info() const override { return info_; }

  Status Light(int channel) override {
    M23_RETURN_IF_ERROR(CheckChannel(channel));
    proto_request_t request{};
    request.command = PROTO_CMD_SET_LED;
    request.arg.set_led.channel = static_cast<uint8_t>(channel);
    M23_RETURN_IF_ERROR(Command(request, fmt::format("light channel {}", channel)).status());
    active_ = true;
    return Status::Ok();
  }

  Status AllOff() override {
    proto_request_t request{};
    request.command = PROTO_CMD_ALL_OFF;
    active_ = false;
    return Command(request, "all off").status();
  }

  Status Arm(int channel) override {
    M23_RETURN_IF_ERROR(CheckChannel(channel));
    if (!info_.has_xsync) return InvalidInput(info_.port + ": this controller has no X-sync input to arm a LED on");
    proto_request_t request{};
    request.command = PROTO_CMD_ARM;
    request.arg.arm.channel = static_cast<uint8_t>(channel);
    M23_RETURN_IF_ERROR(Command(request, fmt::format("arm channel {}", channel)).status());
    active_ = true;
    return Status::Ok();
  }

  Status Flash(int duration_ms) override { return Pulse(PROTO_OUTPUT_FLASH, duration_ms, "flash"); }
  Status Shutter(int duration_ms) override { return Pulse(PROTO_OUTPUT_SHUTTER, duration_ms, "shutter"); }

  Status StageHome() override {
    M23_RETURN_IF_ERROR(CheckStage());
    proto_request_t request{};
    request.command = PROTO_CMD_STAGE_HOME;
    return Command(request, "home the turntable").status();
  }

  Status StageMove(int64_t target_steps) override {
    M23_RETURN_IF_ERROR(CheckStage());
    if (target_steps < -PROTO_STAGE_MAX_TARGET || target_steps > PROTO_STAGE_MAX_TARGET) {
      return InvalidInput(
          fmt::format("turntable target {} steps: outside +-{} steps", target_steps, PROTO_STAGE_MAX_TARGET));
    }
    proto_request_t request{};
    request.command = PROTO_CMD_STAGE_MOVE;
    request.arg.stage_move.target = static_cast<int32_t>(target_steps);
    return Command(request, fmt::format("move the turntable to step {}", target_steps)).status();
  }

  StatusOr<StageReport> GetStageStatus() override {
    M23_RETURN_IF_ERROR(CheckStage());
    proto_request_t request{};
    request.command = PROTO_CMD_STAGE_STATUS;
    M23_ASSIGN_OR_RETURN(const Reply reply, Command(request, "turntable status"));
    proto_stage_status_t s{};
    if (proto_decode_stage_status(reply.payload.data(), reply.payload.size(), &s) != PROTO_OK) {
      return DeviceError(info_.port + ": malformed STAGE_STATUS reply", PROTO_ERR_LENGTH);
    }
    StageReport report;
    report.moving = s.state == PROTO_STAGE_MOVING;
    report.homing = s.state == PROTO_STAGE_HOMING;
    report.homed = s.homed != 0;
    report.enabled = s.enabled != 0;
    report.home_switch = s.home_switch != 0;
    report.position_steps = s.position;
    report.target_steps = s.target;
    report.speed_sps = s.speed_sps;
    report.last_result = s.last_result;
    report.last_result_name = proto_stage_result_name(s.last_result);
    return report;
  }

  Status ConfigureStage(const StageMotion& m) override {
    M23_RETURN_IF_ERROR(CheckStage());
    const std::pair<uint8_t, int> values[] = {{PROTO_SETTING_STAGE_STEPS_PER_REV, m.steps_per_rev},
                                              {PROTO_SETTING_STAGE_MAX_SPEED_SPS, m.max_speed_sps},
                                              {PROTO_SETTING_STAGE_ACCEL_SPS2, m.accel_sps2},
                                              {PROTO_SETTING_STAGE_HOME_SPEED_SPS, m.home_speed_sps},
                                              {PROTO_SETTING_STAGE_HOME_TIMEOUT_MS, m.home_timeout_ms}};
    for (const auto& [key, value] : values) {
      proto_request_t request{};
      request.command = PROTO_CMD_SETTINGS_SET;
      request.arg.settings_set = {key, 0, value};
      M23_RETURN_IF_ERROR(Command(request, fmt::format("turntable setting {} = {}", key, value)).status());
    }
    return Status::Ok();
  }

  StatusOr<LightStatus> GetStatus() override {
    proto_request_t request{};
    request.command = PROTO_CMD_STATUS;
    M23_ASSIGN_OR_RETURN(const Reply reply, Command(request, "status"));
    proto_status_t s{};
    if (proto_decode_status(reply.payload.data(), reply.payload.size(), &s) != PROTO_OK) {
      return DeviceError(info_.port + ": malformed STATUS reply", PROTO_ERR_LENGTH);
    }
    LightStatus status;
    status.lit_channel = s.channel == PROTO_NO_CHANNEL ? -1 : s.channel;
    status.armed_channel = s.armed_channel == PROTO_NO_CHANNEL ? -1 : s.armed_channel;
    status.on_time_ms = s.on_time_ms;
    status.total_on_time_ms = s.total_on_time_ms;
    status.uptime_ms = s.uptime_ms;
    status.faults = s.faults;
    status.fault_names = FaultNames(s.faults);
    status.heat_fraction = s.heat_permille / 1000.0;
    status.hottest_channel = s.hottest_channel == PROTO_NO_CHANNEL ? -1 : s.hottest_channel;
    status.hottest_fraction = s.hottest_permille / 1000.0;
    status.resets_seen = resets_seen_;
    status.resends = resends_;
    if (s.state == PROTO_STATE_IDLE) active_ = false;
    return status;
  }

 private:
  Status CheckStage() const {
    if (!info_.has_stage) {
      return InvalidInput(info_.port + ": this controller's firmware has no turntable channel (firmware " +
                          info_.firmware_version + "; flash firmware 1.1 or later)");
    }
    return Status::Ok();
  }

  Status CheckChannel(int channel) const {
    if (channel < 0 || channel >= info_.channel_count) {
      return InvalidInput(fmt::format("channel {}: the controller on {} has channels 0 to {}", channel, info_.port,
                                      info_.channel_count - 1));
    }
    return Status::Ok();
  }

  Status Pulse(uint8_t output, int duration_ms, const char* what) {
    if (duration_ms < 1 || duration_ms > 65535) {
      return InvalidInput(fmt::format("{} duration: {} ms is outside 1..65535 ms", what, duration_ms));
    }
    proto_request_t request{};
    request.command = PROTO_CMD_PULSE;
    request.arg.pulse.output = output;
    request.arg.pulse.duration_ms = static_cast<uint16_t>(duration_ms);
    return Command(request, fmt::format("{} pulse of {} ms", what, duration_ms)).status();
  }

  // One command: the exchange, the firmware's refusal turned into a Status, and the recovery
  // from a reset noticed on the way.
  StatusOr<Reply> Command(proto_request_t request, const std::string& what) {
    std::lock_guard lock(io_mutex_);
    StatusOr<Reply> reply = TransactLocked(request, what);
    if (reset_pending_) {
      reset_pending_ = false;
      ++resets_seen_;
      log_->warn("light controller on {} reset during '{}': every LED went off; handshaking again", info_.port, what);
      M23_RETURN_IF_ERROR(HelloLocked(/*first=*/false));
      // What the reset interrupted is repeated (commands are idempotent).
      reply = TransactLocked(request, what);
    }
    if (!reply.ok()) return reply;
    if (reply->type == PROTO_TYPE_ERROR) return RefusalStatus(*reply, request, what);
    return reply;
  }

  Status RefusalStatus(const Reply& reply, const proto_request_t& request, const std::string& what) const {
    const std::string name = proto_error_name(reply.error);
    switch (reply.error) {
      case PROTO_ERR_CHANNEL:
        return InvalidInput(fmt::format("{}: the controller on {} refused the channel (it has {})", what, info_.port,
                                        info_.channel_count));
      case PROTO_ERR_TOO_HOT:
        return DeviceError(fmt::format("{}: channel {} on {} is too hot (its duty-cycle budget is spent); let it "
                                       "cool and retry",
                                       what, request.arg.set_led.channel, info_.port),
                           reply.error);
      case PROTO_ERR_BUSY:
        if (request.command == PROTO_CMD_STAGE_HOME || request.command == PROTO_CMD_STAGE_MOVE)
          return Busy(what + ": the turntable on " + info_.port + " is still moving");
        return Busy(what + ": the camera's X-sync contact is already closed");
      case PROTO_ERR_INTERLOCK:
        return DeviceError(
            fmt::format("{}: refused by the controller on {}: {}", what, info_.port,
                        request.command == PROTO_CMD_STAGE_HOME || request.command == PROTO_CMD_STAGE_MOVE
                            ? "a LED is lit or armed (no motion during an exposure)"
                            : "the turntable is moving (no exposure during a motion)"),
            reply.error);
      case PROTO_ERR_NOT_HOMED:
        return DeviceError(fmt::format("{}: the turntable on {} is not homed (after a reset or a motion stopped "
                                       "short): home it first",
                                       what, info_.port),
                           reply.error);
      case PROTO_ERR_SETTING_VALUE:
        return InvalidInput(what + ": the controller on " + info_.port + " refused the value (out of its range)");
      case PROTO_ERR_ARGUMENT: return InvalidInput(what + ": the controller refused the argument (" + name + ")");
      default:
        return DeviceError(fmt::format("{}: the controller on {} answered {}", what, info_.port, name), reply.error);
    }
  }

  Status HelloLocked(bool first) {
    proto_request_t request{};
    request.command = PROTO_CMD_HELLO;
    StatusOr<Reply> reply = TransactLocked(request, "hello");
    if (!reply.ok()) {
      if (reply.status().code() == StatusCode::kTimeout && first) {
        return Failed(fmt::format(
            "{}: no merge23d light controller answered (nothing replied to HELLO in {} attempts of {} ms{}); is this "
            "the right port?",
            info_.port, options_.attempts, options_.reply_timeout_ms,
            unparsed_bytes_ > 0
                ? fmt::format(", and {} bytes that are not our protocol arrived: wrong device on the port",
                              unparsed_bytes_)
                : ""));
      }
      return reply.status();
    }
    reset_pending_ = false;  // the BOOT event of a reset in progress is answered by this hello
    proto_hello_t hello{};
    if (reply->type != PROTO_TYPE_ACK ||
        proto_decode_hello(reply->payload.data(), reply->payload.size(), &hello) != PROTO_OK) {
      return Failed(info_.port + ": the device answered HELLO with something that is not our firmware's reply");
    }
    if (hello.protocol_version != PROTO_VERSION) {
      return Failed(
          fmt::format("{}: firmware {}.{}.{} speaks protocol {} but this merge23d needs protocol {}: {} the "
                      "controller (firmware/ in this repository)",
                      info_.port, hello.fw_major, hello.fw_minor, hello.fw_patch, hello.protocol_version, PROTO_VERSION,
                      hello.protocol_version < PROTO_VERSION ? "update" : "reflash"));
    }
    if (!first && hello.boot_count == info_.boot_count) {
      log_->debug("hello again on {}: same boot count {}", info_.port, hello.boot_count);
    }
    info_.protocol_version = hello.protocol_version;
    info_.firmware_version = fmt::format("{}.{}.{}", hello.fw_major, hello.fw_minor, hello.fw_patch);
    info_.channel_count = hello.channel_count;
    info_.has_flash = hello.capabilities & PROTO_CAP_FLASH;
    info_.has_shutter = hello.capabilities & PROTO_CAP_SHUTTER;
    info_.has_xsync = hello.capabilities & PROTO_CAP_XSYNC;
    info_.has_thermal = hello.capabilities & PROTO_CAP_THERMAL;
    info_.has_stage = hello.capabilities & PROTO_CAP_STAGE;
    info_.boot_count = hello.boot_count;
    active_ = false;
    if (first) {
      log_->info("light controller on {}: firmware {}, protocol {}, {} channels", info_.port, info_.firmware_version,
                 info_.protocol_version, info_.channel_count);
    }
    return Status::Ok();
  }

  // Waits for the BOOT event that follows the reset an open causes on an Arduino.
  void WaitForBanner() {
    const auto deadline = Clock::now() + milliseconds(options_.banner_timeout_ms);
    uint8_t buffer[128];
    while (Clock::now() < deadline) {
      auto n = port_->Read(buffer, sizeof buffer, deadline);
      if (!n.ok() || *n == 0) return;
      for (size_t i = 0; i < *n; ++i) {
        uint8_t packet[PROTO_MAX_PACKET];
        uint8_t len = 0;
        if (proto_deframer_push(&deframer_, buffer[i], packet, &len) != PROTO_DEFRAME_PACKET) continue;
        proto_reply_t reply{};
        if (proto_parse_reply(packet, len, &reply) == PROTO_OK && reply.type == PROTO_TYPE_EVENT &&
            reply.code == PROTO_EVENT_BOOT) {
          log_->debug("boot banner from {}", info_.port);
          return;
        }
      }
    }
  }

  void HandleEvent(const proto_reply_t& event) {
    if (event.code == PROTO_EVENT_BOOT) {
      reset_pending_ = true;
      active_ = false;
    } else if (event.code == PROTO_EVENT_SAFETY_OFF) {
      proto_safety_event_t e{};
      if (proto_decode_safety_event(event.payload, event.payload_len, &e) == PROTO_OK) {
        static const char* kReasons[] = {"?", "comms watchdog", "maximum on-time", "thermal budget"};
        log_->warn("light controller on {} cut channel {} after {} ms ({})", info_.port, e.channel, e.on_time_ms,
                   kReasons[e.reason < 4 ? e.reason : 0]);
      }
      active_ = false;
    } else if (event.code == PROTO_EVENT_STAGE) {
      proto_stage_event_t e{};
      if (proto_decode_stage_event(event.payload, event.payload_len, &e) == PROTO_OK) {
        if (e.result == PROTO_STAGE_RESULT_DONE) {
          log_->debug("turntable on {}: at step {}", info_.port, e.position);
        } else {
          log_->warn("turntable on {}: {} at step {}", info_.port, proto_stage_result_name(e.result), e.position);
        }
      }
    } else if (event.code == PROTO_EVENT_SYNC) {
      proto_sync_event_t e{};
      if (proto_decode_sync_event(event.payload, event.payload_len, &e) == PROTO_OK && !e.closed) {
        log_->debug("X-sync opened: channel {} was lit {} ms", e.channel, e.on_time_ms);
      }
    }
  }

  // One request and its reply, with retries; io_mutex_ held.
  StatusOr<Reply> TransactLocked(proto_request_t request, const std::string& what) {
    request.seq = next_seq_;
    next_seq_ = next_seq_ == 255 ? 1 : next_seq_ + 1;
    uint8_t packet[PROTO_MAX_PACKET];
    const size_t packet_len = proto_encode_request(&request, packet, sizeof packet);
    M23_CHECK(packet_len > 0) << "cannot encode command " << static_cast<int>(request.command);
    uint8_t frame[PROTO_MAX_FRAME];
    const size_t frame_len = proto_frame_encode(packet, packet_len, frame, sizeof frame);
    M23_CHECK(frame_len > 0);

    for (int attempt = 1; attempt <= options_.attempts; ++attempt) {
      if (attempt > 1) {
        ++resends_;
        log_->debug("{}: attempt {} of '{}'", info_.port, attempt, what);
        // Let the line go quiet first: one corrupted frame can draw several error replies
        // (a flipped bit can split it in two), and they must not be taken for this attempt's.
        M23_RETURN_IF_ERROR(SettleLocked());
      }
      const auto deadline = Clock::now() + milliseconds(options_.reply_timeout_ms);
      // A leading delimiter ends whatever partial frame line noise left in the firmware's buffer.
      uint8_t wire[PROTO_MAX_FRAME + 1];
      wire[0] = PROTO_DELIMITER;
      std::copy(frame, frame + frame_len, wire + 1);
      if (log_->should_log(spdlog::level::trace)) {
        log_->trace("{} -> {:02x}", info_.port, fmt::join(wire, wire + frame_len + 1, " "));
      }
      Status written = port_->Write(wire, frame_len + 1, deadline);
      if (written.code() == StatusCode::kTimeout) continue;
      M23_RETURN_IF_ERROR(written);
      last_sent_ = Clock::now();
      StatusOr<std::optional<Reply>> reply = AwaitReply(request, deadline);
      if (!reply.ok()) return reply.status();
      if (reply->has_value()) return std::move(**reply);
    }
    return Timeout(fmt::format("{}: no valid answer to '{}' after {} attempts of {} ms", info_.port, what,
                               options_.attempts, options_.reply_timeout_ms));
  }

  // Reads until the line has been quiet for 10 ms (at most 100 ms), handling events and dropping
  // replies (the firmware answers a resent sequence number from its cache, so none is lost).
  Status SettleLocked() {
    const auto give_up = Clock::now() + milliseconds(100);
    uint8_t buffer[128];
    while (Clock::now() < give_up) {
      M23_ASSIGN_OR_RETURN(const size_t n, port_->Read(buffer, sizeof buffer, Clock::now() + milliseconds(10)));
      if (n == 0) return Status::Ok();
      for (size_t i = 0; i < n; ++i) {
        uint8_t packet[PROTO_MAX_PACKET];
        uint8_t len = 0;
        if (proto_deframer_push(&deframer_, buffer[i], packet, &len) != PROTO_DEFRAME_PACKET) continue;
        proto_reply_t reply{};
        if (proto_parse_reply(packet, len, &reply) == PROTO_OK && reply.type == PROTO_TYPE_EVENT) HandleEvent(reply);
      }
    }
    return Status::Ok();
  }

  // The reply to `request`, or nullopt when this attempt must be repeated (deadline, corrupted
  // frame, or the firmware saying it could not read the request).
  StatusOr<std::optional<Reply>> AwaitReply(const proto_request_t& request, Clock::time_point deadline) {
    uint8_t buffer[128];
    while (true) {
      M23_ASSIGN_OR_RETURN(const size_t n, port_->Read(buffer, sizeof buffer, deadline));
      if (n == 0) return std::optional<Reply>();
      if (log_->should_log(spdlog::level::trace)) {
        log_->trace("{} <- {:02x}", info_.port, fmt::join(buffer, buffer + n, " "));
      }
      bool retry = false;
      unparsed_bytes_ += static_cast<int64_t>(n);
      for (size_t i = 0; i < n; ++i) {
        uint8_t packet[PROTO_MAX_PACKET];
        uint8_t len = 0;
        const proto_deframe_result_t result = proto_deframer_push(&deframer_, buffer[i], packet, &len);
        if (result == PROTO_DEFRAME_ERROR) {
          retry = true;  // a reply may have been lost in it
          continue;
        }
        if (result != PROTO_DEFRAME_PACKET) continue;
        proto_reply_t reply{};
        if (proto_parse_reply(packet, len, &reply) != PROTO_OK) continue;
        unparsed_bytes_ = 0;  // the line speaks our protocol
        if (reply.type == PROTO_TYPE_EVENT) {
          HandleEvent(reply);
          continue;
        }
        if (reply.type == PROTO_TYPE_ERROR && IsTransmissionError(reply.error)) {
          retry = true;
          continue;
        }
        if (reply.seq != request.seq || reply.code != request.command) continue;  // stale
        Reply out;
        out.type = reply.type;
        out.command = reply.code;
        out.error = reply.error;
        out.payload.assign(reply.payload, reply.payload + reply.payload_len);
        return std::optional<Reply>(std::move(out));
      }
      if (retry) return std::optional<Reply>();
    }
  }

  // While a channel is lit or armed, keep the comms watchdog fed.
  void KeepAlive() {
    std::unique_lock lock(keepalive_mutex_);
    while (!stop_) {
      keepalive_cv_.wait_for(lock, milliseconds(options_.keepalive_ms / 2));
      if (stop_ || !active_) continue;
      if (Clock::now() - last_sent_.load() < milliseconds(options_.keepalive_ms)) continue;
      lock.unlock();
      auto status = GetStatus();
      if (!status.ok()) log_->warn("keep-alive to {} failed: {}", info_.port, status.status().ToString());
      lock.lock();
    }
  }

  std::unique_ptr<SerialPort> port_;
  LightControllerOptions options_;
  std::shared_ptr<spdlog::logger> log_;
  LightControllerInfo info_;
  std::mutex io_mutex_;  // one exchange at a time on the line
  proto_deframer_t deframer_{};
  uint8_t next_seq_ = 1;
  bool reset_pending_ = false;
  int resets_seen_ = 0;
  int64_t unparsed_bytes_ = 0;  // received since the last valid packet
  int64_t resends_ = 0;         // attempts after the first, over every request
  std::atomic<bool> active_{false};
  std::atomic<Clock::time_point> last_sent_{Clock::now()};
  std::mutex keepalive_mutex_;
  std::condition_variable keepalive_cv_;
  bool stop_ = false;
  std::thread keepalive_;
};

}  // namespace

StatusOr<std::unique_ptr<LightController>> ConnectLightController(std::unique_ptr<SerialPort> port,
                                                                  const LightControllerOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  auto controller = std::make_unique<SerialLightController>(std::move(port), options);
  M23_RETURN_IF_ERROR(controller->Connect());
  return std::unique_ptr<LightController>(std::move(controller));
}

}  // namespace m23
