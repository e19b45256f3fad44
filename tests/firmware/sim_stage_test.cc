// Firmware in the loop: the turntable's stepper channel, measured on the simulated pins. The
// simulator counts the STEP pulses in the DIR direction while /ENABLE is low and closes the home
// switch at its position 0, so every figure here is what a motor on the real board would do.
#include <gtest/gtest.h>

#include <cmath>
#include <thread>

#include "tests/firmware/sim_client.h"

namespace m23::firmware::testing {
namespace {

class SimStageTest : public ::testing::Test {
 protected:
  void Start(LightSimOptions options = DefaultSimOptions()) {
    const std::string error = rig_.Start(options);
    ASSERT_TRUE(error.empty()) << error;
  }
  RawSerialClient& client() { return *rig_.client; }
  LightSim& sim() { return *rig_.sim; }

  Reply Send(const proto_request_t& r) {
    const Exchange ex = client().Transact(r, Millis(300), 2);
    EXPECT_TRUE(ex.reply.has_value()) << "no reply to " << proto_command_name(r.command);
    return ex.reply.value_or(Reply{});
  }
  void Ack(const proto_request_t& r) {
    const Reply reply = Send(r);
    EXPECT_TRUE(reply.is_ack()) << proto_command_name(r.command) << " -> ERROR " << proto_error_name(reply.error);
  }
  proto_stage_status_t Stage() {
    proto_stage_status_t s{};
    const Reply r = Send(StageStatus());
    EXPECT_EQ(proto_decode_stage_status(r.payload.data(), r.payload.size(), &s), PROTO_OK);
    return s;
  }
  uint16_t Faults() {
    proto_status_t s{};
    const Reply r = Send(Status());
    EXPECT_EQ(proto_decode_status(r.payload.data(), r.payload.size(), &s), PROTO_OK);
    return s.faults;
  }
  // Polls STAGE_STATUS (which also feeds the comms watchdog, as the host driver does) until the
  // stage is at rest; returns the STAGE event that ended the motion.
  proto_stage_event_t WaitStageEnd(Millis timeout) {
    const auto deadline = Clock::now() + timeout;
    while (Clock::now() < deadline && Stage().state != PROTO_STAGE_IDLE) std::this_thread::sleep_for(Millis(50));
    const auto ev = client().WaitEvent(PROTO_EVENT_STAGE, Millis(300));
    proto_stage_event_t e{};
    EXPECT_TRUE(ev.has_value()) << "no STAGE event";
    if (ev) {
      EXPECT_EQ(proto_decode_stage_event(ev->payload.data(), ev->payload.size(), &e), PROTO_OK);
    }
    return e;
  }
  void Home() {
    Ack(StageHome());
    const proto_stage_event_t e = WaitStageEnd(Millis(15000));
    ASSERT_EQ(e.result, PROTO_STAGE_RESULT_DONE) << proto_stage_result_name(e.result);
  }

  SimRig rig_;
};

TEST_F(SimStageTest, HomesAtTheSwitchAndMovesBothWaysToTheCountedStep) {
  Start();
  proto_stage_status_t s = Stage();
  EXPECT_EQ(s.homed, 0);
  EXPECT_EQ(s.enabled, 0);  // motor off from reset until the first motion
  EXPECT_FALSE(sim().stage_enabled());
  EXPECT_EQ(Send(StageMove(100)).error, PROTO_ERR_NOT_HOMED);
  EXPECT_EQ(sim().StageSteps(), 1000);  // nothing moved

  Home();
  s = Stage();
  EXPECT_EQ(s.homed, 1);
  EXPECT_EQ(s.position, 0);
  EXPECT_EQ(s.home_switch, 1);
  EXPECT_EQ(sim().StageSteps(), 0);  // the switch's first closed step, approached from above
  EXPECT_TRUE(sim().stage_enabled());

  for (const int32_t target : {800, -1234, 3200, 401, 401, -3}) {
    Ack(StageMove(target));
    const proto_stage_event_t e = WaitStageEnd(Millis(8000));
    EXPECT_EQ(e.result, PROTO_STAGE_RESULT_DONE);
    EXPECT_EQ(e.position, target);
    EXPECT_EQ(Stage().position, target);
    EXPECT_EQ(sim().StageSteps(), target) << "pulses counted on the pins after the move to " << target;
  }
  EXPECT_EQ(sim().Stats().stage_lost_steps, 0u);
  std::printf("[measured] stage: %llu step pulses, every move ended on its step\n",
              static_cast<unsigned long long>(sim().Stats().stage_steps));
}

TEST_F(SimStageTest, MovesFollowTheTrapezoidOfTheSettings) {
  Start();
  Home();
  // Defaults: 1600 steps/s cruise, 3200 steps/s^2: 0.5 s and 400 steps to reach cruise. A move of
  // 800 steps is a triangle of 1.0 s; one of 2400 steps is 0.5 + 1.0 + 0.5 = 2.0 s.
  for (const auto& [distance, expected_s] : {std::pair{800, 1.0}, std::pair{2400, 2.0}}) {
    const int32_t from = Stage().position;
    size_t mark = rig_.log.size();
    const uint64_t t0 = sim().SimTimeNs();
    Ack(StageMove(from + distance));
    WaitStageEnd(Millis(6000));
    // The sim's kStage events come at most 20 ms apart while it turns and 1 ms after the last
    // step: the last one carrying the target is within ~1 ms of the end of the motion.
    uint64_t end_ns = 0;
    for (;;) {
      auto e = rig_.log.WaitFor(IsKind(SimEvent::Kind::kStage, from + distance), Millis(200), &mark);
      if (!e) break;
      end_ns = e->sim_time_ns;
    }
    ASSERT_GT(end_ns, 0u);
    const double took_s = SimMs(t0, end_ns) / 1000.0;
    EXPECT_NEAR(took_s, expected_s, 0.05 * expected_s) << distance << " steps";
    std::printf("[measured] stage: %d steps in %.3f s (trapezoid %.3f s)\n", distance, took_s, expected_s);
  }
  // A slower cruise set over the protocol takes effect on the next move: 3200 steps at 800 steps/s
  // (0.25 s ramps of 100 steps each): 0.25 + 3000/800 + 0.25 = 4.25 s.
  Ack(SettingsSet(PROTO_SETTING_STAGE_MAX_SPEED_SPS, 0, 800));
  const int32_t from = Stage().position;
  const uint64_t t0 = sim().SimTimeNs();
  Ack(StageMove(from - 3200));
  WaitStageEnd(Millis(8000));
  const double took_s = SimMs(t0, sim().SimTimeNs()) / 1000.0;
  EXPECT_GT(took_s, 4.25 * 0.97);
  EXPECT_EQ(sim().StageSteps(), from - 3200);
}

TEST_F(SimStageTest, AMotorThatCannotFollowLosesStepsTheSimulatorShows) {
  // A motor that slips above 1200 steps/s under a firmware set to cruise at 1600: the firmware
  // believes it reached its target, the pulses that moved the turntable say otherwise. This is
  // what makes an acceleration or speed bug visible in the virtual rig's photographs.
  LightSimOptions options = DefaultSimOptions();
  options.stage_max_step_rate = 1200;
  Start(options);
  Home();
  Ack(StageMove(2400));
  EXPECT_EQ(WaitStageEnd(Millis(6000)).position, 2400);
  EXPECT_GT(sim().Stats().stage_lost_steps, 100u);
  EXPECT_LT(sim().StageSteps(), 2300);
}

TEST_F(SimStageTest, HomingFromInsideTheSwitchBacksOffFirst) {
  LightSimOptions options = DefaultSimOptions();
  options.stage_start_steps = 3200 * 2 - 5;  // switch closed: 5 steps below a turn's zero
  Start(options);
  Home();
  EXPECT_EQ(sim().StageSteps(), 3200 * 2);
  EXPECT_EQ(Stage().position, 0);
}

TEST_F(SimStageTest, HomingTimeoutStopsTheMotorAndSaysSo) {
  Start();
  Ack(SettingsSet(PROTO_SETTING_STAGE_HOME_SPEED_SPS, 0, 100));  // 10 s to reach the switch
  Ack(SettingsSet(PROTO_SETTING_STAGE_HOME_TIMEOUT_MS, 0, 500));
  Ack(StageHome());
  const proto_stage_event_t e = WaitStageEnd(Millis(3000));
  EXPECT_EQ(e.result, PROTO_STAGE_RESULT_HOME_TIMEOUT) << proto_stage_result_name(e.result);
  const proto_stage_status_t s = Stage();
  EXPECT_EQ(s.homed, 0);
  EXPECT_EQ(s.enabled, 0);
  EXPECT_FALSE(sim().stage_enabled());
  // About 50 steps at 100 steps/s in 0.5 s, and nothing after the stop.
  const int64_t at = sim().StageSteps();
  EXPECT_GT(1000 - at, 30);
  EXPECT_LT(1000 - at, 60);
  std::this_thread::sleep_for(Millis(200));
  EXPECT_EQ(sim().StageSteps(), at);
  EXPECT_TRUE(Faults() & PROTO_FAULT_STAGE_HOME);
  EXPECT_EQ(Send(StageMove(10)).error, PROTO_ERR_NOT_HOMED);
}

TEST_F(SimStageTest, HomingGivesUpAfterATurnAndAnEighthWithoutTheSwitch) {
  Start();
  // The firmware is told a turn is 200 steps; the switch is 1000 steps away.
  Ack(SettingsSet(PROTO_SETTING_STAGE_STEPS_PER_REV, 0, 200));
  Ack(StageHome());
  const proto_stage_event_t e = WaitStageEnd(Millis(3000));
  EXPECT_EQ(e.result, PROTO_STAGE_RESULT_HOME_NOT_FOUND) << proto_stage_result_name(e.result);
  EXPECT_EQ(sim().StageSteps(), 1000 - 225);
  EXPECT_FALSE(sim().stage_enabled());
}

TEST_F(SimStageTest, NoMoveWhileALedIsLitOrArmedAndNoLightWhileItMoves) {
  Start();
  Home();
  Ack(SetLed(3));
  EXPECT_EQ(Send(StageMove(500)).error, PROTO_ERR_INTERLOCK);
  EXPECT_EQ(Send(StageHome()).error, PROTO_ERR_INTERLOCK);
  Ack(AllOff());
  Ack(Arm(4));
  EXPECT_EQ(Send(StageMove(500)).error, PROTO_ERR_INTERLOCK);
  Ack(AllOff());
  std::this_thread::sleep_for(Millis(50));
  EXPECT_EQ(sim().StageSteps(), 0);  // nothing moved

  Ack(StageMove(1600));
  std::this_thread::sleep_for(Millis(100));
  EXPECT_EQ(Send(SetLed(3)).error, PROTO_ERR_INTERLOCK);
  EXPECT_EQ(Send(Arm(3)).error, PROTO_ERR_INTERLOCK);
  EXPECT_EQ(Send(StageMove(0)).error, PROTO_ERR_BUSY);
  EXPECT_EQ(sim().LitChannel(), -1);
  EXPECT_EQ(WaitStageEnd(Millis(4000)).position, 1600);
  Ack(SetLed(3));  // at rest again
}

TEST_F(SimStageTest, CommsLossMidMoveStopsTheMotor) {
  Start();
  Home();
  Ack(SettingsSet(PROTO_SETTING_COMMS_TIMEOUT_MS, 0, 200));
  Ack(StageMove(6400));  // 4.5 s of motion; the host now falls silent
  std::this_thread::sleep_for(Millis(600));
  EXPECT_FALSE(sim().stage_enabled());
  // Stopped 200-201 ms after the request: 0.5 * 3200 steps/s^2 * (0.2 s)^2 = 64 steps into the ramp.
  const int64_t at = sim().StageSteps();
  EXPECT_GT(at, 50);
  EXPECT_LT(at, 80);
  std::this_thread::sleep_for(Millis(200));
  EXPECT_EQ(sim().StageSteps(), at);  // stopped, not coasting on
  const proto_stage_event_t e = WaitStageEnd(Millis(500));
  EXPECT_EQ(e.result, PROTO_STAGE_RESULT_COMMS_TIMEOUT) << proto_stage_result_name(e.result);
  EXPECT_EQ(e.position, at);
  const proto_stage_status_t s = Stage();
  EXPECT_EQ(s.homed, 0);  // a motor stopped at speed may have slipped: home again
  EXPECT_EQ(s.enabled, 0);
  const uint16_t faults = Faults();
  EXPECT_TRUE(faults & PROTO_FAULT_STAGE_HALTED);
  EXPECT_TRUE(faults & PROTO_FAULT_COMMS_TIMEOUT);
  EXPECT_EQ(Send(StageMove(0)).error, PROTO_ERR_NOT_HOMED);
  std::printf("[measured] stage: comms loss stopped the motor after %lld steps (64 expected at 200 ms)\n",
              static_cast<long long>(at));
}

TEST_F(SimStageTest, AllOffByteAndResetStopTheMotor) {
  Start();
  Home();
  Ack(StageMove(6400));
  std::this_thread::sleep_for(Millis(300));
  ASSERT_TRUE(client().SendAllOffByte());
  std::this_thread::sleep_for(Millis(50));
  EXPECT_FALSE(sim().stage_enabled());
  const proto_stage_event_t e = WaitStageEnd(Millis(500));
  EXPECT_EQ(e.result, PROTO_STAGE_RESULT_ALL_OFF);

  Home();
  Ack(StageMove(6400));
  std::this_thread::sleep_for(Millis(300));
  sim().Reset();
  ASSERT_TRUE(client().WaitEvent(PROTO_EVENT_BOOT, Millis(2000)));
  const int64_t at = sim().StageSteps();
  EXPECT_FALSE(sim().stage_enabled());  // the board's pull-up on /ENABLE through the reset
  std::this_thread::sleep_for(Millis(200));
  EXPECT_EQ(sim().StageSteps(), at);
  const proto_stage_status_t s = Stage();
  EXPECT_EQ(s.homed, 0);
  EXPECT_EQ(s.state, PROTO_STAGE_IDLE);
}

}  // namespace
}  // namespace m23::firmware::testing
