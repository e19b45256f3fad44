// Firmware in the loop: the real ELF in simavr, driven over its pty by a raw termios client.
// Protocol behaviour: handshake, one-LED-at-a-time, errors and retries, settings, reset.
#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <thread>

#include "firmware/version.h"
#include "tests/firmware/sim_client.h"

namespace m23::firmware::testing {
namespace {

class SimProtocolTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const std::string error = rig_.Start(DefaultSimOptions());
    ASSERT_TRUE(error.empty()) << error;
  }
  RawSerialClient& client() { return *rig_.client; }
  LightSim& sim() { return *rig_.sim; }

  // Transact and require an ACK.
  Reply Ack(const proto_request_t& r) {
    const Exchange ex = client().Transact(r);
    EXPECT_TRUE(ex.reply.has_value()) << "no reply to " << proto_command_name(r.command);
    if (!ex.reply) return {};
    EXPECT_TRUE(ex.reply->is_ack()) << proto_command_name(r.command) << " -> ERROR "
                                    << proto_error_name(ex.reply->error);
    return *ex.reply;
  }

  SimRig rig_;
};

TEST_F(SimProtocolTest, HandshakeReportsVersionsChannelsAndCapabilities) {
  proto_hello_t boot;
  ASSERT_EQ(proto_decode_hello(rig_.boot->payload.data(), rig_.boot->payload.size(), &boot), PROTO_OK);
  const Exchange ex = client().Transact(Hello());
  ASSERT_TRUE(ex.reply && ex.reply->is_ack());
  proto_hello_t h;
  ASSERT_EQ(proto_decode_hello(ex.reply->payload.data(), ex.reply->payload.size(), &h), PROTO_OK);
  EXPECT_EQ(h.protocol_version, PROTO_VERSION);
  EXPECT_EQ(h.fw_major, FW_VERSION_MAJOR);
  EXPECT_EQ(h.fw_minor, FW_VERSION_MINOR);
  EXPECT_EQ(h.fw_patch, FW_VERSION_PATCH);
  EXPECT_EQ(h.channel_count, PROTO_DEFAULT_CHANNEL_COUNT);
  EXPECT_EQ(h.max_channels, PROTO_MAX_CHANNELS);
  EXPECT_EQ(h.capabilities, PROTO_CAP_FLASH | PROTO_CAP_SHUTTER | PROTO_CAP_XSYNC | PROTO_CAP_RT_ALL_OFF |
                                PROTO_CAP_THERMAL | PROTO_CAP_SETTINGS | PROTO_CAP_STAGE);
  EXPECT_EQ(h.boot_count, 1u);  // fresh EEPROM
  EXPECT_EQ(h.settings_defaulted, 1);
  EXPECT_EQ(h.boot_count, boot.boot_count);
  // Round trip: 6 + 21 bytes at 115200 baud is ~2.5 ms on the wire; allow 50 ms on a busy host.
  const double rtt_ms = WallMs(ex.sent, ex.reply->received);
  EXPECT_LT(rtt_ms, 50.0);
  std::printf("[measured] HELLO round trip %.2f ms\n", rtt_ms);
  EXPECT_EQ(sim().LitChannel(), -1);  // dark after reset
}

TEST_F(SimProtocolTest, EachChannelLightsExactlyItsOwnOutput) {
  std::vector<double> latency_ms;
  for (int ch = 0; ch < static_cast<int>(PROTO_MAX_CHANNELS); ++ch) {
    size_t mark = rig_.log.size();
    const auto sent = Clock::now();
    const Reply r = Ack(SetLed(static_cast<uint8_t>(ch)));
    ASSERT_EQ(r.payload, std::vector<uint8_t>{static_cast<uint8_t>(ch)});
    const auto lit = rig_.log.WaitFor(IsLeds(ch), Millis(200), &mark);
    ASSERT_TRUE(lit) << "channel " << ch << " never lit";
    EXPECT_EQ(lit->lit_mask, 1ull << ch) << "channel " << ch;
    latency_ms.push_back(WallMs(sent, lit->wall_time));
    // Between the previous channel going dark and this one lighting, nothing else was lit.
    for (const SimEvent& e : rig_.log.Snapshot()) {
      if (e.kind == SimEvent::Kind::kLeds) {
        ASSERT_NE(e.value, -2) << "two channels lit at once";
      }
    }
  }
  Ack(AllOff());
  size_t mark = 0;
  EXPECT_TRUE(rig_.log.WaitFor(IsLeds(-1), Millis(100), &mark));
  EXPECT_EQ(sim().LitMask(), 0u);
  // Frame (~8 bytes, 0.7 ms) + 64-bit shift (~0.1 ms) + pty: median < 10 ms. Each exchange is
  // bounded by the 200 ms wait above; the worst of 64 measures the host's scheduler, not this
  // path (104 ms once in CI with a browser test beside it), so it is printed, not asserted;
  // `bench soak` reports the per-frame light time.
  std::sort(latency_ms.begin(), latency_ms.end());
  EXPECT_LT(latency_ms[latency_ms.size() / 2], 10.0);
  std::printf("[measured] SET_LED write -> pin: median %.2f ms, worst of 64 %.2f ms\n",
              latency_ms[latency_ms.size() / 2], latency_ms.back());
}

TEST_F(SimProtocolTest, RepeatedSetLedKeepsTheChannelLitWithoutAGlitch) {
  Ack(SetLed(5));
  size_t mark = 0;
  ASSERT_TRUE(rig_.log.WaitFor(IsLeds(5), Millis(100), &mark));
  for (int i = 0; i < 5; ++i) Ack(SetLed(5));
  // No off/on edge: the only LED events after the first are none at all.
  const auto later = rig_.log.WaitFor(IsKind(SimEvent::Kind::kLeds, -1), Millis(50), &mark);
  EXPECT_FALSE(later) << "channel 5 went dark on a repeated SET_LED";
}

TEST_F(SimProtocolTest, CorruptedFrameGetsAnErrorAndTheRetrySucceeds) {
  proto_request_t r = SetLed(9);
  r.seq = client().NextSeq();
  uint8_t packet[PROTO_MAX_PACKET], frame[PROTO_MAX_FRAME];
  const size_t n = proto_encode_request(&r, packet, sizeof packet);
  const size_t f = proto_frame_encode(packet, n, frame, sizeof frame);
  std::vector<uint8_t> bad(frame, frame + f);
  bad[2] ^= 0x10;  // the channel byte: COBS stays valid, CRC does not
  ASSERT_TRUE(client().WriteRaw(bad));
  const auto nak = client().ReadPacket(Millis(200));
  ASSERT_TRUE(nak);
  EXPECT_TRUE(nak->is_error());
  EXPECT_EQ(nak->error, PROTO_ERR_CRC);
  EXPECT_EQ(nak->seq, r.seq);  // best effort, intact here
  EXPECT_EQ(sim().LitChannel(), -1) << "a corrupted SET_LED lit something";
  // The retry: same seq, intact bytes.
  const Exchange ex = client().Transact(r);
  ASSERT_TRUE(ex.reply && ex.reply->is_ack());
  size_t mark = 0;
  EXPECT_TRUE(rig_.log.WaitFor(IsLeds(9), Millis(100), &mark));
  // The firmware counted the bad frame.
  const Exchange st = client().Transact(Status());
  proto_status_t s;
  ASSERT_EQ(proto_decode_status(st.reply->payload.data(), st.reply->payload.size(), &s), PROTO_OK);
  EXPECT_EQ(s.frame_errors, 1);
  EXPECT_TRUE(s.faults & PROTO_FAULT_FRAME_ERROR);
}

TEST_F(SimProtocolTest, RetryWithTheSameSeqIsAnsweredFromCacheNotExecutedTwice) {
  int pulses = 0;
  proto_request_t r = Pulse(PROTO_OUTPUT_FLASH, 20);
  r.seq = client().NextSeq();
  size_t mark = rig_.log.size();
  const Exchange first = client().Transact(r);
  const Exchange again = client().Transact(r);  // as if the first reply had been lost
  ASSERT_TRUE(first.reply && again.reply);
  EXPECT_TRUE(first.reply->is_ack());
  EXPECT_EQ(first.reply->payload, again.reply->payload);
  const auto on = rig_.log.WaitFor(IsKind(SimEvent::Kind::kFlash, 1), Millis(100), &mark);
  ASSERT_TRUE(on);
  const auto off = rig_.log.WaitFor(IsKind(SimEvent::Kind::kFlash, 0), Millis(100), &mark);
  ASSERT_TRUE(off);
  ++pulses;
  // A second pulse would show within 100 ms.
  EXPECT_FALSE(rig_.log.WaitFor(IsKind(SimEvent::Kind::kFlash, 1), Millis(100), &mark));
  EXPECT_EQ(pulses, 1);
  // Pulse width from the hardware timer: 20 ms, +0/-1 ms tick phase, +-0.1 ms tolerance.
  const double width = SimMs(on->sim_time_ns, off->sim_time_ns);
  EXPECT_NEAR(width, 19.5, 0.6);
  std::printf("[measured] 20 ms flash pulse: %.3f ms\n", width);
  // A new seq does execute again.
  Ack(Pulse(PROTO_OUTPUT_SHUTTER, 5));
  EXPECT_TRUE(rig_.log.WaitFor(IsKind(SimEvent::Kind::kShutter, 1), Millis(100), &mark));
}

TEST_F(SimProtocolTest, ErrorCodesForBadRequests) {
  struct Case {
    proto_request_t request;
    uint8_t error;
  };
  const std::vector<Case> cases = {
      {SetLed(64), PROTO_ERR_CHANNEL},
      {Arm(200), PROTO_ERR_CHANNEL},
      {Pulse(PROTO_OUTPUT_FLASH, 0), PROTO_ERR_ARGUMENT},
      {Pulse(PROTO_OUTPUT_FLASH, PROTO_DEFAULT_MAX_PULSE_MS + 1), PROTO_ERR_ARGUMENT},
      {Pulse(9, 10), PROTO_ERR_ARGUMENT},
      {SettingsGet(99), PROTO_ERR_SETTING_KEY},
      {SettingsSet(PROTO_SETTING_MAX_ON_MS, 0, 0), PROTO_ERR_SETTING_VALUE},
      {SettingsSet(PROTO_SETTING_COMMS_TIMEOUT_MS, 0, 70000), PROTO_ERR_SETTING_VALUE},
  };
  for (const Case& c : cases) {
    const Exchange ex = client().Transact(c.request);
    ASSERT_TRUE(ex.reply);
    EXPECT_TRUE(ex.reply->is_error()) << proto_command_name(c.request.command);
    EXPECT_EQ(ex.reply->code, c.request.command);
    EXPECT_EQ(ex.reply->error, c.error) << proto_command_name(c.request.command) << ": got "
                                        << proto_error_name(ex.reply->error);
  }
  // Unknown command and wrong length, built by hand.
  for (const auto& [packet, error] : std::vector<std::pair<std::vector<uint8_t>, uint8_t>>{
           {{client().NextSeq(), 0x30}, PROTO_ERR_UNKNOWN_COMMAND},
           {{client().NextSeq(), PROTO_CMD_SET_LED, 1, 2}, PROTO_ERR_LENGTH}}) {
    uint8_t frame[PROTO_MAX_FRAME];
    const size_t n = proto_frame_encode(packet.data(), packet.size(), frame, sizeof frame);
    ASSERT_TRUE(client().WriteRaw(std::vector<uint8_t>(frame, frame + n)));
    const auto r = client().ReadPacket(Millis(200));
    ASSERT_TRUE(r);
    EXPECT_TRUE(r->is_error());
    EXPECT_EQ(r->seq, packet[0]);
    EXPECT_EQ(r->error, error) << proto_error_name(r->error);
  }
  // An oversize frame: 200 bytes without a delimiter.
  std::vector<uint8_t> junk(200, 0x55);
  junk.push_back(0);
  ASSERT_TRUE(client().WriteRaw(junk));
  const auto r = client().ReadPacket(Millis(300));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->error, PROTO_ERR_OVERSIZE);
  // Settings were not touched by the rejected writes.
  const Reply v = Ack(SettingsGet(PROTO_SETTING_MAX_ON_MS));
  proto_setting_t s;
  ASSERT_EQ(proto_decode_setting(v.payload.data(), v.payload.size(), &s), PROTO_OK);
  EXPECT_EQ(s.value, PROTO_DEFAULT_MAX_ON_MS);
}

TEST_F(SimProtocolTest, GarbageOnTheLineDoesNotStopTheProtocol) {
  std::mt19937 rng(7);
  std::vector<uint8_t> garbage(300);
  for (auto& b : garbage) b = static_cast<uint8_t>(rng() % 254 + 1);  // no 00, no FF
  garbage.push_back(0);
  ASSERT_TRUE(client().WriteRaw(garbage));
  // One OVERSIZE error for the 300-byte run, then a normal exchange.
  const auto nak = client().ReadPacket(Millis(300));
  ASSERT_TRUE(nak);
  EXPECT_TRUE(nak->is_error());
  EXPECT_EQ(nak->error, PROTO_ERR_OVERSIZE);
  const Exchange ex = client().Transact(Hello(), Millis(500));
  ASSERT_TRUE(ex.reply && ex.reply->is_ack());
  EXPECT_EQ(sim().LitChannel(), -1);
}

TEST_F(SimProtocolTest, SettingsSurviveAResetOnlyWhenSaved) {
  Ack(SettingsSet(PROTO_SETTING_COMMS_TIMEOUT_MS, 0, 2500));
  Ack(SettingsSet(PROTO_SETTING_LED_AZIMUTH_CDEG, 17, 12345));
  Ack(SettingsSave());
  Ack(SettingsSet(PROTO_SETTING_MAX_ON_MS, 0, 1234));  // not saved
  sim().Reset();
  const auto boot = client().WaitEvent(PROTO_EVENT_BOOT, Millis(1000));
  ASSERT_TRUE(boot);
  proto_hello_t h;
  ASSERT_EQ(proto_decode_hello(boot->payload.data(), boot->payload.size(), &h), PROTO_OK);
  EXPECT_EQ(h.settings_defaulted, 0);  // the image verified: magic, version, CRC
  EXPECT_EQ(h.boot_count, 2u);
  auto get = [&](uint8_t key, uint8_t index) {
    const Reply v = Ack(SettingsGet(key, index));
    proto_setting_t s{};
    EXPECT_EQ(proto_decode_setting(v.payload.data(), v.payload.size(), &s), PROTO_OK);
    return s.value;
  };
  EXPECT_EQ(get(PROTO_SETTING_COMMS_TIMEOUT_MS, 0), 2500);
  EXPECT_EQ(get(PROTO_SETTING_LED_AZIMUTH_CDEG, 17), 12345);
  EXPECT_EQ(get(PROTO_SETTING_LED_AZIMUTH_CDEG, 16), 9000);  // default ring: 64 x 5.625 deg
  EXPECT_EQ(get(PROTO_SETTING_MAX_ON_MS, 0), PROTO_DEFAULT_MAX_ON_MS);
}

TEST_F(SimProtocolTest, ResetMidSessionIsDetectedAndTheLinkRecovers) {
  proto_hello_t before;
  proto_decode_hello(rig_.boot->payload.data(), rig_.boot->payload.size(), &before);
  Ack(SetLed(3));
  size_t mark = 0;
  ASSERT_TRUE(rig_.log.WaitFor(IsLeds(3), Millis(100), &mark));
  const auto reset_at = Clock::now();
  sim().Reset();
  // The LED goes dark with the reset (pins float, /OE pull-up) ...
  const auto dark = rig_.log.WaitFor(IsLeds(-1), Millis(200), &mark);
  ASSERT_TRUE(dark);
  // ... and the host learns of it from the BOOT event: a new boot count.
  const auto boot = client().WaitEvent(PROTO_EVENT_BOOT, Millis(1000));
  ASSERT_TRUE(boot);
  const double detect_ms = WallMs(reset_at, boot->received);
  proto_hello_t after;
  ASSERT_EQ(proto_decode_hello(boot->payload.data(), boot->payload.size(), &after), PROTO_OK);
  EXPECT_EQ(after.boot_count, before.boot_count + 1);
  // Boot takes ~10 ms of firmware time (EEPROM reads, 64-bit clear); 100 ms on a busy host.
  EXPECT_LT(detect_ms, 100.0);
  std::printf("[measured] reset -> BOOT event at the host: %.2f ms\n", detect_ms);
  // The session continues: the state is idle and commands work.
  const Exchange st = client().Transact(Status());
  ASSERT_TRUE(st.reply && st.reply->is_ack());
  proto_status_t s;
  ASSERT_EQ(proto_decode_status(st.reply->payload.data(), st.reply->payload.size(), &s), PROTO_OK);
  EXPECT_EQ(s.state, PROTO_STATE_IDLE);
  EXPECT_EQ(s.channel, PROTO_NO_CHANNEL);
  EXPECT_LT(s.uptime_ms, 1000u);
  Ack(SetLed(4));
  EXPECT_TRUE(rig_.log.WaitFor(IsLeds(4), Millis(100), &mark));
}

TEST_F(SimProtocolTest, ArmedLedFollowsTheXSyncContact) {
  Ack(Arm(12));
  size_t mark = rig_.log.size();
  EXPECT_EQ(sim().LitChannel(), -1);  // armed, not lit
  sim().SetXSync(true);
  const auto closed = rig_.log.WaitFor(IsKind(SimEvent::Kind::kXSync, 1), Millis(100), &mark);
  ASSERT_TRUE(closed);
  const auto lit = rig_.log.WaitFor(IsLeds(12), Millis(100), &mark);
  ASSERT_TRUE(lit);
  // INT0 only has to unblank /OE: a few microseconds.
  const double on_latency_us = SimMs(closed->sim_time_ns, lit->sim_time_ns) * 1000.0;
  EXPECT_LT(on_latency_us, 20.0);
  std::this_thread::sleep_for(Millis(30));
  sim().SetXSync(false);
  const auto opened = rig_.log.WaitFor(IsKind(SimEvent::Kind::kXSync, 0), Millis(100), &mark);
  ASSERT_TRUE(opened);
  const auto dark = rig_.log.WaitFor(IsLeds(-1), Millis(100), &mark);
  ASSERT_TRUE(dark);
  const double off_latency_us = SimMs(opened->sim_time_ns, dark->sim_time_ns) * 1000.0;
  EXPECT_LT(off_latency_us, 20.0);
  std::printf("[measured] X-sync close -> LED on %.2f us, open -> LED off %.2f us\n", on_latency_us, off_latency_us);
  // Both edges were reported; the opening one carries the measured on-time.
  const auto e1 = client().WaitEvent(PROTO_EVENT_SYNC, Millis(200));
  const auto e2 = client().WaitEvent(PROTO_EVENT_SYNC, Millis(200));
  ASSERT_TRUE(e1 && e2);
  proto_sync_event_t s1, s2;
  ASSERT_EQ(proto_decode_sync_event(e1->payload.data(), e1->payload.size(), &s1), PROTO_OK);
  ASSERT_EQ(proto_decode_sync_event(e2->payload.data(), e2->payload.size(), &s2), PROTO_OK);
  EXPECT_EQ(s1.closed, 1);
  EXPECT_EQ(s2.closed, 0);
  EXPECT_EQ(s2.channel, 12);
  const double lit_ms = SimMs(lit->sim_time_ns, dark->sim_time_ns);
  EXPECT_NEAR(static_cast<double>(s2.on_time_ms), lit_ms, 1.5);
  // One shot: the next sync does nothing.
  sim().SetXSync(true);
  EXPECT_FALSE(rig_.log.WaitFor(IsLeds(12), Millis(50), &mark));
  // Arming while the contact is closed is refused.
  const Exchange busy = client().Transact(Arm(12));
  ASSERT_TRUE(busy.reply);
  EXPECT_EQ(busy.reply->error, PROTO_ERR_BUSY);
  sim().SetXSync(false);
}

// The interface for other processes (the virtual camera): status file and socket.
TEST(SimStatusOutputs, FileAndSocketTellWhichLedIsLit) {
  const char* tmp_env = std::getenv("M23_TEST_TMP");
  const std::filesystem::path dir =
      std::filesystem::path(tmp_env ? tmp_env : std::filesystem::temp_directory_path().string()) /
      ("lightsim_" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  LightSimOptions options = DefaultSimOptions();
  options.status_file = (dir / "state").string();
  options.status_socket = (dir / "sock").string();
  SimRig rig;
  const std::string error = rig.Start(options);
  ASSERT_TRUE(error.empty()) << error;
  const Exchange ex = rig.client->Transact(SetLed(21));
  ASSERT_TRUE(ex.reply && ex.reply->is_ack());
  size_t mark = 0;
  ASSERT_TRUE(rig.log.WaitFor(IsLeds(21), Millis(100), &mark));
  std::this_thread::sleep_for(Millis(5));  // the file is rewritten at the next quantum

  std::ifstream file(options.status_file);
  std::string line;
  std::getline(file, line);
  EXPECT_EQ(line.rfind("led=21 mask=0x200000 flash=0 shutter=0 xsync=0 ", 0), 0u) << line;

  const int fd = socket(AF_UNIX, SOCK_STREAM, 0);
  ASSERT_GE(fd, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::snprintf(addr.sun_path, sizeof addr.sun_path, "%s", options.status_socket.c_str());
  ASSERT_EQ(connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
  auto read_line = [fd] {
    std::string out;
    char c;
    while (read(fd, &c, 1) == 1 && c != '\n') out.push_back(c);
    return out;
  };
  ASSERT_EQ(write(fd, "state\n", 6), 6);
  EXPECT_EQ(read_line().rfind("led=21 ", 0), 0u);
  // Subscribed, every pin event arrives as a line.
  ASSERT_EQ(write(fd, "watch\n", 6), 6);
  EXPECT_EQ(read_line().rfind("led=21 ", 0), 0u);
  ASSERT_TRUE(rig.client->Transact(AllOff()).reply);
  EXPECT_NE(read_line().find("leds -1"), std::string::npos);
  close(fd);
  rig.sim->Stop();
  std::filesystem::remove_all(dir);
}

// simavr's ELF reader trusts its input: what is not a whole AVR ELF is refused before it is read.
TEST(SimFirmwareFile, NonAvrOrTruncatedElfIsRefusedByName) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / ("m23-elf-" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  std::ifstream good(DefaultSimOptions().firmware_elf, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(good)), std::istreambuf_iterator<char>());
  ASSERT_GT(bytes.size(), 1000u);
  std::ofstream(dir / "half.elf", std::ios::binary) << bytes.substr(0, bytes.size() / 2);
  std::ofstream(dir / "text.elf") << std::string(200, 'x');  // long enough for a header
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"/proc/self/exe", "not a 32-bit little-endian ELF"},  // this x86-64 test program
      {(dir / "half.elf").string(), "outside the file (truncated?)"},
      {(dir / "text.elf").string(), "not an ELF file"},
  };
  for (const auto& [path, expected] : cases) {
    LightSimOptions options = DefaultSimOptions();
    options.firmware_elf = path;
    std::string error;
    EXPECT_EQ(LightSim::Create(options, &error), nullptr) << path;
    EXPECT_NE(error.find(path), std::string::npos) << error;
    EXPECT_NE(error.find(expected), std::string::npos) << path << ": " << error;
  }
  LightSimOptions slow = DefaultSimOptions();
  slow.speed = 1e-9;
  std::string error;
  EXPECT_EQ(LightSim::Create(slow, &error), nullptr);
  EXPECT_NE(error.find("LightSimOptions.speed"), std::string::npos) << error;
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace m23::firmware::testing
