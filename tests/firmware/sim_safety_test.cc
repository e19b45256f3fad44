// Firmware in the loop: safety behaviour measured on the simulated pins.
// Real-time all-off latency, comms watchdog, maximum on-time, thermal budget, line noise.
#include <gtest/gtest.h>

#include <algorithm>
#include <thread>

#include "tests/firmware/sim_client.h"

namespace m23::firmware::testing {
namespace {

class SimSafetyTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const std::string error = rig_.Start(Options());
    ASSERT_TRUE(error.empty()) << error;
  }
  virtual LightSimOptions Options() { return DefaultSimOptions(); }
  RawSerialClient& client() { return *rig_.client; }
  LightSim& sim() { return *rig_.sim; }

  Reply Ack(const proto_request_t& r) {
    const Exchange ex = client().Transact(r);
    EXPECT_TRUE(ex.reply.has_value()) << "no reply to " << proto_command_name(r.command);
    if (!ex.reply) return {};
    EXPECT_TRUE(ex.reply->is_ack()) << proto_command_name(r.command) << " -> ERROR "
                                    << proto_error_name(ex.reply->error);
    return *ex.reply;
  }

  proto_status_t GetStatus(uint8_t flags = 0) {
    proto_status_t s{};
    const Reply r = Ack(Status(flags));
    EXPECT_EQ(proto_decode_status(r.payload.data(), r.payload.size(), &s), PROTO_OK);
    return s;
  }

  // Last byte handed to the firmware's UART at or before index `before` of the log.
  std::optional<SimEvent> LastRx(size_t before) {
    const auto events = rig_.log.Snapshot();
    for (size_t i = std::min(before, events.size()); i-- > 0;) {
      if (events[i].kind == SimEvent::Kind::kUartRx) return events[i];
    }
    return std::nullopt;
  }

  SimRig rig_;
};

TEST_F(SimSafetyTest, RealTimeAllOffByteActsInTheReceiveInterrupt) {
  std::vector<double> sim_us, wall_ms;
  for (int i = 0; i < 20; ++i) {
    Ack(SetLed(static_cast<uint8_t>(i)));
    size_t mark = rig_.log.size();
    ASSERT_TRUE(rig_.log.WaitFor(IsLeds(i), Millis(100), &mark) || sim().LitChannel() == i);
    mark = rig_.log.size();
    const auto sent = Clock::now();
    ASSERT_TRUE(client().SendAllOffByte());
    const auto rx = rig_.log.WaitFor(IsKind(SimEvent::Kind::kUartRx, PROTO_RT_ALL_OFF), Millis(100), &mark);
    ASSERT_TRUE(rx);
    size_t after_rx = mark;
    const auto dark = rig_.log.WaitFor(IsLeds(-1), Millis(100), &after_rx);
    ASSERT_TRUE(dark);
    sim_us.push_back(SimMs(rx->sim_time_ns, dark->sim_time_ns) * 1000.0);
    wall_ms.push_back(WallMs(sent, dark->wall_time));
  }
  std::sort(sim_us.begin(), sim_us.end());
  std::sort(wall_ms.begin(), wall_ms.end());
  // From the byte entering the UART: one byte time for the UART model (~95 us at 115200 8N1)
  // plus the ISR entry (< 5 us). Expected 90..110 us.
  EXPECT_GT(sim_us.front(), 50.0);
  EXPECT_LT(sim_us.back(), 120.0);
  // From the host's write(): pty + one simulator quantum (100 us) + two byte times; < 5 ms.
  EXPECT_LT(wall_ms[wall_ms.size() / 2], 5.0);
  std::printf(
      "[measured] all-off byte: UART->pin %.1f..%.1f us (sim), write->pin median %.2f "
      "ms, max %.2f ms (wall)\n",
      sim_us.front(), sim_us.back(), wall_ms[wall_ms.size() / 2], wall_ms.back());
  // Counted, not answered (real-time bytes have no reply), state idle.
  const proto_status_t s = GetStatus();
  EXPECT_EQ(s.rt_all_off_count, 20);
  EXPECT_EQ(s.state, PROTO_STATE_IDLE);
  EXPECT_EQ(s.faults & PROTO_FAULT_FRAME_ERROR, 0);
}

TEST_F(SimSafetyTest, AllOffByteSupersedesAQueuedSetLed) {
  // SET_LED and the all-off byte back to back: the LED must end dark (never stay lit).
  proto_request_t r = SetLed(6);
  r.seq = client().NextSeq();
  uint8_t packet[PROTO_MAX_PACKET], frame[PROTO_MAX_FRAME];
  const size_t n = proto_frame_encode(packet, proto_encode_request(&r, packet, sizeof packet), frame, sizeof frame);
  std::vector<uint8_t> bytes(frame, frame + n);
  bytes.push_back(PROTO_RT_ALL_OFF);  // the frame's own delimiter is the boundary
  ASSERT_TRUE(client().WriteRaw(bytes));
  const auto reply = client().ReadPacket(Millis(200));
  ASSERT_TRUE(reply);
  std::this_thread::sleep_for(Millis(20));
  EXPECT_EQ(sim().LitChannel(), -1);
  EXPECT_EQ(GetStatus().state, PROTO_STATE_IDLE);
}

TEST_F(SimSafetyTest, CommsWatchdogTurnsTheLedOffAfterHostSilence) {
  size_t mark = rig_.log.size();
  const auto sent = Clock::now();
  Ack(SetLed(7));
  const auto lit = rig_.log.WaitFor(IsLeds(7), Millis(100), &mark);
  ASSERT_TRUE(lit);
  // Silence from now on.
  const auto dark = rig_.log.WaitFor(IsLeds(-1), Millis(2000), &mark);
  ASSERT_TRUE(dark) << "LED still lit 2 s after the host went silent";
  const auto last_rx = LastRx(mark);
  ASSERT_TRUE(last_rx);
  // Default comms_timeout_ms 1000, counted by the 1 kHz tick from the last valid frame and cut
  // when exceeded: expected 1000.0..1001.1 ms (tick phase + frame processing); tolerance
  // 1000.0..1003 ms -- never early.
  const double silence_ms = SimMs(last_rx->sim_time_ns, dark->sim_time_ns);
  EXPECT_GE(silence_ms, 1000.0);
  EXPECT_LE(silence_ms, 1003.0);
  // Wall clock: the simulation may only fall behind (lag), never run ahead.
  const double wall = WallMs(sent, dark->wall_time);
  EXPECT_GE(wall, 998.0);
  EXPECT_LE(wall, 1150.0);
  std::printf("[measured] comms watchdog: %.3f ms simulated after the last byte, %.1f ms wall\n", silence_ms, wall);
  const auto event = client().WaitEvent(PROTO_EVENT_SAFETY_OFF, Millis(200));
  ASSERT_TRUE(event);
  proto_safety_event_t e;
  ASSERT_EQ(proto_decode_safety_event(event->payload.data(), event->payload.size(), &e), PROTO_OK);
  EXPECT_EQ(e.reason, PROTO_CUT_COMMS_TIMEOUT);
  EXPECT_EQ(e.channel, 7);
  EXPECT_NEAR(static_cast<double>(e.on_time_ms), 1001.0, 2.0);
  const proto_status_t s = GetStatus(PROTO_STATUS_FLAG_CLEAR_FAULTS);
  EXPECT_TRUE(s.faults & PROTO_FAULT_COMMS_TIMEOUT);
  EXPECT_EQ(s.state, PROTO_STATE_IDLE);
  EXPECT_EQ(GetStatus().faults & PROTO_FAULT_COMMS_TIMEOUT, 0);  // cleared
}

TEST_F(SimSafetyTest, TrafficKeepsTheCommsWatchdogQuiet) {
  Ack(SetLed(8));
  size_t mark = rig_.log.size();
  // 2.4 s of STATUS polls every 300 ms: well inside the 1 s timeout.
  for (int i = 0; i < 8; ++i) {
    std::this_thread::sleep_for(Millis(300));
    ASSERT_EQ(GetStatus().channel, 8) << "cut after " << (i + 1) * 300 << " ms";
  }
  EXPECT_FALSE(rig_.log.WaitFor(IsLeds(-1), Millis(1), &mark));
}

TEST_F(SimSafetyTest, MaximumOnTimeIsEnforcedByTheHardwareTimer) {
  size_t mark = rig_.log.size();
  Ack(SetLed(11));
  const auto lit = rig_.log.WaitFor(IsLeds(11), Millis(100), &mark);
  ASSERT_TRUE(lit);
  // Keep the host talking so that only the on-time limit can act.
  std::optional<SimEvent> dark;
  const auto give_up = Clock::now() + Millis(7000);
  while (!dark && Clock::now() < give_up) {
    client().Transact(Status(), Millis(100));
    dark = rig_.log.WaitFor(IsLeds(-1), Millis(250), &mark);
  }
  ASSERT_TRUE(dark) << "LED still lit after 7 s";
  // Default max_on_ms 5000, counted while /OE is low: expected 4999.0..5000.1 ms; +-2 ms.
  const double on_ms = SimMs(lit->sim_time_ns, dark->sim_time_ns);
  EXPECT_NEAR(on_ms, 5000.0, 2.0);
  std::printf("[measured] maximum on-time cut-off: %.3f ms simulated\n", on_ms);
  const auto event = client().WaitEvent(PROTO_EVENT_SAFETY_OFF, Millis(300));
  ASSERT_TRUE(event);
  proto_safety_event_t e;
  ASSERT_EQ(proto_decode_safety_event(event->payload.data(), event->payload.size(), &e), PROTO_OK);
  EXPECT_EQ(e.reason, PROTO_CUT_MAX_ON_TIME);
  EXPECT_EQ(e.on_time_ms, 5000u);
  const proto_status_t s = GetStatus();
  EXPECT_TRUE(s.faults & PROTO_FAULT_MAX_ON_TIME);
  EXPECT_NEAR(static_cast<double>(s.last_on_time_ms), 5000.0, 1.0);
}

TEST_F(SimSafetyTest, MaximumOnTimeFollowsItsSetting) {
  Ack(SettingsSet(PROTO_SETTING_MAX_ON_MS, 0, 250));
  size_t mark = rig_.log.size();
  Ack(SetLed(1));
  const auto lit = rig_.log.WaitFor(IsLeds(1), Millis(100), &mark);
  ASSERT_TRUE(lit);
  const auto dark = rig_.log.WaitFor(IsLeds(-1), Millis(600), &mark);
  ASSERT_TRUE(dark);
  EXPECT_NEAR(SimMs(lit->sim_time_ns, dark->sim_time_ns), 250.0, 2.0);
}

TEST_F(SimSafetyTest, ThermalBudgetCutsAndRefusesAHotChannel) {
  // Capacity 400 ms at 10 % duty: lit from cold, heat grows 1000 - 100 = 900 units/ms against
  // 400000: the model cuts after 444.4 ms; the main loop checks on every tick (+1 ms). The heat is
  // counted in whole milliseconds of the tick clock, so a channel lit just before a tick is
  // charged that whole millisecond: the cut may come up to 1 ms early (443.99 ms seen once,
  // lit 0.01 ms before a tick, on a loaded machine).
  Ack(SettingsSet(PROTO_SETTING_THERMAL_CAPACITY_MS, 0, 400));
  Ack(SettingsSet(PROTO_SETTING_DUTY_PERMILLE, 0, 100));
  size_t mark = rig_.log.size();
  Ack(SetLed(2));
  const auto lit = rig_.log.WaitFor(IsLeds(2), Millis(100), &mark);
  ASSERT_TRUE(lit);
  const auto dark = rig_.log.WaitFor(IsLeds(-1), Millis(900), &mark);
  ASSERT_TRUE(dark);
  const double on_ms = SimMs(lit->sim_time_ns, dark->sim_time_ns);
  EXPECT_GE(on_ms, 443.4);
  EXPECT_LE(on_ms, 446.5);
  std::printf("[measured] thermal cut after %.2f ms (model 444 ms)\n", on_ms);
  const auto event = client().WaitEvent(PROTO_EVENT_SAFETY_OFF, Millis(200));
  ASSERT_TRUE(event);
  proto_safety_event_t e;
  ASSERT_EQ(proto_decode_safety_event(event->payload.data(), event->payload.size(), &e), PROTO_OK);
  EXPECT_EQ(e.reason, PROTO_CUT_THERMAL);
  // Hot: refused with an error the host can show; another channel is fine.
  const Exchange hot = client().Transact(SetLed(2));
  ASSERT_TRUE(hot.reply);
  EXPECT_EQ(hot.reply->error, PROTO_ERR_TOO_HOT);
  EXPECT_EQ(sim().LitChannel(), -1);
  Ack(SetLed(3));
  Ack(AllOff());
  // Cooling at 100 units/ms: below the 90 % relight threshold (360000) 400 ms after the cut
  // (+ up to 8 ms of batched cooling). Polled every ~10 ms, timed on the simulated clock.
  double first_lightable_ms = -1, last_hot_ms = -1;
  while (first_lightable_ms < 0 && SimMs(dark->sim_time_ns, sim().SimTimeNs()) < 1500) {
    const Reply r = Ack(ChannelStatus(2));
    const double t = SimMs(dark->sim_time_ns, sim().SimTimeNs());
    proto_channel_status_t cs;
    ASSERT_EQ(proto_decode_channel_status(r.payload.data(), r.payload.size(), &cs), PROTO_OK);
    if (cs.lightable) {
      first_lightable_ms = t;
      EXPECT_LT(cs.heat_permille, PROTO_THERMAL_RELIGHT_PERMILLE);
    } else {
      last_hot_ms = t;
      EXPECT_GE(cs.heat_permille, PROTO_THERMAL_RELIGHT_PERMILLE);
      std::this_thread::sleep_for(Millis(10));
    }
  }
  ASSERT_GT(first_lightable_ms, 0) << "channel 2 never cooled down";
  EXPECT_GE(first_lightable_ms, 399.0);  // never earlier than the model allows
  EXPECT_LE(first_lightable_ms, 550.0);  // poll period and host load
  std::printf("[measured] channel lightable again %.1f ms after the cut (last hot %.1f ms)\n", first_lightable_ms,
              last_hot_ms);
  Ack(SetLed(2));
  EXPECT_TRUE(rig_.log.WaitFor(IsLeds(2), Millis(100), &mark));
}

// Noise on both directions; the client retries with the same seq, the firmware answers retries
// from its cache: every command succeeds and no pulse is ever doubled.
class SimNoiseTest : public SimSafetyTest {
 protected:
  LightSimOptions Options() override {
    LightSimOptions o = DefaultSimOptions();
    o.noise_seed = 42;
    return o;  // noise switched on after the handshake
  }
};

TEST_F(SimNoiseTest, RetriesSucceedAndPulsesAreNeverDoubled) {
  LineNoise to_device{0.01, 0.005};  // per byte: 1 % bit flips, 0.5 % drops
  LineNoise to_host{0.005, 0.0};
  sim().SetLineNoise(to_device, to_host);
  size_t mark = rig_.log.size();
  int ok = 0, retried = 0, naks = 0;
  const int kPulses = 40;
  for (int i = 0; i < kPulses; ++i) {
    const Exchange ex = client().Transact(Pulse(PROTO_OUTPUT_SHUTTER, 2), Millis(60), 8);
    if (ex.reply && ex.reply->is_ack()) ++ok;
    if (ex.attempts > 1) ++retried;
    naks += ex.naks;
    std::this_thread::sleep_for(Millis(4));  // let the 2 ms pulse end
  }
  sim().SetLineNoise({}, {});
  std::this_thread::sleep_for(Millis(20));
  int pulses = 0;
  while (rig_.log.WaitFor(IsKind(SimEvent::Kind::kShutter, 1), Millis(1), &mark)) ++pulses;
  const auto stats = sim().Stats();
  std::printf(
      "[measured] noise: %d/%d acknowledged, %d retried, %d NAKs, %llu flipped, "
      "%llu dropped, %d pulses\n",
      ok, kPulses, retried, naks, static_cast<unsigned long long>(stats.noise_flipped),
      static_cast<unsigned long long>(stats.noise_dropped), pulses);
  EXPECT_EQ(ok, kPulses);
  EXPECT_GT(stats.noise_flipped + stats.noise_dropped, 0u);  // the noise did act
  // Every acknowledged pulse happened exactly once; a retry of a lost reply did not re-fire.
  // A request lost entirely and then retried is still one pulse.
  EXPECT_EQ(pulses, kPulses);
}

}  // namespace
}  // namespace m23::firmware::testing
