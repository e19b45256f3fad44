// sim_client.cc -- raw termios protocol client and event log for the firmware-in-the-loop tests.
#include "tests/firmware/sim_client.h"

#include <fcntl.h>
#include <poll.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace m23::firmware::testing {

std::unique_ptr<RawSerialClient> RawSerialClient::Open(const std::string& path, std::string* error) {
  const int fd = ::open(path.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    if (error) *error = "open(" + path + "): " + std::strerror(errno);
    return nullptr;
  }
  termios tio{};
  if (tcgetattr(fd, &tio) != 0) {
    if (error) *error = "tcgetattr(" + path + "): " + std::strerror(errno);
    ::close(fd);
    return nullptr;
  }
  cfmakeraw(&tio);
  cfsetispeed(&tio, B115200);
  cfsetospeed(&tio, B115200);
  tio.c_cflag |= CLOCAL | CREAD;
  tio.c_cc[VMIN] = 0;
  tio.c_cc[VTIME] = 0;
  if (tcsetattr(fd, TCSANOW, &tio) != 0) {
    if (error) *error = "tcsetattr(" + path + "): " + std::strerror(errno);
    ::close(fd);
    return nullptr;
  }
  return std::unique_ptr<RawSerialClient>(new RawSerialClient(fd));
}

RawSerialClient::~RawSerialClient() {
  if (fd_ >= 0) ::close(fd_);
}

bool RawSerialClient::WriteRaw(const std::vector<uint8_t>& bytes) {
  size_t done = 0;
  const auto deadline = Clock::now() + Millis(1000);
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd_, bytes.data() + done, bytes.size() - done);
    if (n > 0) {
      done += static_cast<size_t>(n);
    } else if (n < 0 && errno != EAGAIN && errno != EINTR) {
      return false;
    } else {
      if (Clock::now() > deadline) return false;
      pollfd p{fd_, POLLOUT, 0};
      ::poll(&p, 1, 10);
    }
  }
  return true;
}

std::vector<uint8_t> RawSerialClient::SendRequest(const proto_request_t& request) {
  uint8_t packet[PROTO_MAX_PACKET];
  uint8_t frame[PROTO_MAX_FRAME];
  const size_t len = proto_encode_request(&request, packet, sizeof packet);
  const size_t n = proto_frame_encode(packet, len, frame, sizeof frame);
  std::vector<uint8_t> bytes(frame, frame + n);
  WriteRaw(bytes);
  return bytes;
}

bool RawSerialClient::SendAllOffByte() {
  return WriteRaw({PROTO_DELIMITER, PROTO_RT_ALL_OFF});
}

uint8_t RawSerialClient::NextSeq() {
  seq_ = seq_ == 255 ? 1 : static_cast<uint8_t>(seq_ + 1);
  return seq_;
}

void RawSerialClient::Flush() {
  tcflush(fd_, TCIFLUSH);
  uint8_t buf[256];
  while (::read(fd_, buf, sizeof buf) > 0) {
  }
  rx_.clear();
}

std::optional<Reply> RawSerialClient::ReadPacket(Millis timeout) {
  const auto deadline = Clock::now() + timeout;
  for (;;) {
    uint8_t byte;
    const ssize_t n = ::read(fd_, &byte, 1);
    if (n == 1) {
      if (byte != PROTO_DELIMITER) {
        if (rx_.size() < 4096) rx_.push_back(byte);
        continue;
      }
      if (rx_.empty()) continue;  // the firmware's leading delimiter
      uint8_t packet[PROTO_MAX_PACKET];
      const int len = proto_cobs_decode(rx_.data(), rx_.size(), packet, sizeof packet);
      rx_.clear();
      if (len < static_cast<int>(PROTO_MIN_PACKET) ||
          proto_crc16(packet, static_cast<size_t>(len) - 2) != proto_get_u16(packet + len - 2)) {
        ++bad_frames_;
        continue;
      }
      proto_reply_t r;
      if (proto_parse_reply(packet, static_cast<size_t>(len) - 2, &r) != PROTO_OK) {
        ++bad_frames_;
        continue;
      }
      Reply out;
      out.seq = r.seq;
      out.type = r.type;
      out.code = r.code;
      out.error = r.error;
      out.payload.assign(r.payload, r.payload + r.payload_len);
      out.received = Clock::now();
      return out;
    }
    const auto now = Clock::now();
    if (now >= deadline) return std::nullopt;
    pollfd p{fd_, POLLIN, 0};
    const auto left = std::chrono::duration_cast<Millis>(deadline - now).count();
    ::poll(&p, 1, static_cast<int>(left > 0 ? left : 1));
  }
}

Exchange RawSerialClient::Transact(proto_request_t request, Millis timeout, int max_retries) {
  if (request.seq == 0) request.seq = NextSeq();
  Exchange ex;
  ex.sent = Clock::now();
  for (int attempt = 0; attempt <= max_retries; ++attempt) {
    ++ex.attempts;
    SendRequest(request);
    const auto deadline = Clock::now() + timeout;
    bool retry = false;
    while (!retry) {
      const auto now = Clock::now();
      if (now >= deadline) break;
      auto r = ReadPacket(std::chrono::duration_cast<Millis>(deadline - now) + Millis(1));
      if (!r) break;
      if (r->is_event()) {
        events_.push_back(*r);
        continue;
      }
      const bool frame_error = r->is_error() && r->code == 0 &&
                               (r->error == PROTO_ERR_FRAME || r->error == PROTO_ERR_CRC ||
                                r->error == PROTO_ERR_OVERSIZE || r->error == PROTO_ERR_RX_OVERFLOW);
      if (frame_error || (r->is_error() && r->error == PROTO_ERR_RX_OVERFLOW)) {
        ++ex.naks;
        retry = true;  // our frame (or one before it) was damaged: send it again
        continue;
      }
      if (r->seq != request.seq) continue;  // a late reply to an earlier attempt
      ex.reply = *r;
      return ex;
    }
  }
  return ex;
}

std::optional<Reply> RawSerialClient::WaitEvent(uint8_t event_code, Millis timeout) {
  for (; events_seen_ < events_.size(); ++events_seen_) {
    if (events_[events_seen_].code == event_code) return events_[events_seen_++];
  }
  const auto deadline = Clock::now() + timeout;
  for (;;) {
    const auto now = Clock::now();
    if (now >= deadline) return std::nullopt;
    auto r = ReadPacket(std::chrono::duration_cast<Millis>(deadline - now) + Millis(1));
    if (!r) return std::nullopt;
    if (!r->is_event()) continue;
    events_.push_back(*r);
    if (r->code == event_code) {
      events_seen_ = events_.size();
      return r;
    }
  }
}

// ---- EventLog ------------------------------------------------------------------------------------

void EventLog::Add(const SimEvent& event) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    events_.push_back(event);
  }
  cv_.notify_all();
}

size_t EventLog::size() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return events_.size();
}

std::optional<SimEvent> EventLog::WaitFor(const std::function<bool(const SimEvent&)>& pred, Millis timeout,
                                          size_t* from) {
  std::unique_lock<std::mutex> lock(mutex_);
  const auto deadline = Clock::now() + timeout;
  size_t i = *from;
  for (;;) {
    for (; i < events_.size(); ++i) {
      if (pred(events_[i])) {
        *from = i + 1;
        return events_[i];
      }
    }
    if (cv_.wait_until(lock, deadline) == std::cv_status::timeout) {
      for (; i < events_.size(); ++i) {
        if (pred(events_[i])) {
          *from = i + 1;
          return events_[i];
        }
      }
      return std::nullopt;
    }
  }
}

std::vector<SimEvent> EventLog::Snapshot() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return events_;
}

std::function<bool(const SimEvent&)> IsLeds(int channel) {
  return [channel](const SimEvent& e) { return e.kind == SimEvent::Kind::kLeds && e.value == channel; };
}

std::function<bool(const SimEvent&)> IsKind(SimEvent::Kind kind, int value) {
  return [kind, value](const SimEvent& e) { return e.kind == kind && e.value == value; };
}

// ---- request builders ------------------------------------------------------------------------------

namespace {
proto_request_t Make(uint8_t command) {
  proto_request_t r{};
  r.command = command;
  return r;
}
}  // namespace

proto_request_t Hello() {
  return Make(PROTO_CMD_HELLO);
}
proto_request_t SetLed(uint8_t channel) {
  auto r = Make(PROTO_CMD_SET_LED);
  r.arg.set_led.channel = channel;
  return r;
}
proto_request_t AllOff() {
  return Make(PROTO_CMD_ALL_OFF);
}
proto_request_t Arm(uint8_t channel) {
  auto r = Make(PROTO_CMD_ARM);
  r.arg.arm.channel = channel;
  return r;
}
proto_request_t Pulse(uint8_t output, uint16_t duration_ms) {
  auto r = Make(PROTO_CMD_PULSE);
  r.arg.pulse.output = output;
  r.arg.pulse.duration_ms = duration_ms;
  return r;
}
proto_request_t Status(uint8_t flags) {
  auto r = Make(PROTO_CMD_STATUS);
  r.arg.status.flags = flags;
  return r;
}
proto_request_t SettingsGet(uint8_t key, uint8_t index) {
  auto r = Make(PROTO_CMD_SETTINGS_GET);
  r.arg.settings_get.key = key;
  r.arg.settings_get.index = index;
  return r;
}
proto_request_t SettingsSet(uint8_t key, uint8_t index, int32_t value) {
  auto r = Make(PROTO_CMD_SETTINGS_SET);
  r.arg.settings_set.key = key;
  r.arg.settings_set.index = index;
  r.arg.settings_set.value = value;
  return r;
}
proto_request_t SettingsSave() {
  return Make(PROTO_CMD_SETTINGS_SAVE);
}
proto_request_t ChannelStatus(uint8_t channel) {
  auto r = Make(PROTO_CMD_CHANNEL_STATUS);
  r.arg.channel_status.channel = channel;
  return r;
}

proto_request_t StageHome() {
  return Make(PROTO_CMD_STAGE_HOME);
}

proto_request_t StageMove(int32_t target) {
  auto r = Make(PROTO_CMD_STAGE_MOVE);
  r.arg.stage_move.target = target;
  return r;
}

proto_request_t StageStatus() {
  return Make(PROTO_CMD_STAGE_STATUS);
}

std::string SimRig::Start(const LightSimOptions& options) {
  std::string error;
  sim = LightSim::Create(options, &error);
  if (!sim) return "LightSim::Create: " + error;
  sim->SetEventCallback([this](const SimEvent& e) { log.Add(e); });
  client = RawSerialClient::Open(sim->pty_name(), &error);
  if (!client) return "RawSerialClient::Open: " + error;
  sim->Start();
  boot = client->WaitEvent(PROTO_EVENT_BOOT, Millis(2000));
  if (!boot) return "no BOOT event within 2 s of the start";
  return "";
}

LightSimOptions DefaultSimOptions() {
  LightSimOptions o;
  o.firmware_elf = M23_FIRMWARE_ELF;
  return o;
}

double SimMs(uint64_t from_ns, uint64_t to_ns) {
  return (static_cast<double>(to_ns) - static_cast<double>(from_ns)) * 1e-6;
}

double WallMs(Clock::time_point from, Clock::time_point to) {
  return std::chrono::duration<double, std::milli>(to - from).count();
}

}  // namespace m23::firmware::testing
