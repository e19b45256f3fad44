// The turntable driver through the real serial driver to the real firmware in simavr: the angles
// it reports against the step pulses the simulator counted, and the three faults a rig meets
// (homing that times out, a move while a LED is lit, the host's line dying mid-move), each with
// an error that says what happened and the motor stopped.
#include <gtest/gtest.h>

#include <future>
#include <thread>

#include "drivers/light/light_controller.h"
#include "drivers/stage/turntable.h"
#include "firmware/sim/light_sim.h"

namespace m23 {
namespace {

using std::chrono::milliseconds;

class TurntableSimTest : public ::testing::Test {
 protected:
  void Start(int64_t start_steps = 1000) {
    firmware::LightSimOptions options;
    options.firmware_elf = M23_FIRMWARE_ELF;
    options.stage_start_steps = start_steps;
    std::string error;
    sim_ = firmware::LightSim::Create(options, &error);
    ASSERT_NE(sim_, nullptr) << error;
    sim_->Start();
    std::this_thread::sleep_for(milliseconds(50));
    LightControllerOptions c;
    c.port = sim_->pty_name();
    c.banner_timeout_ms = 0;
    auto opened = OpenLightController(c);
    ASSERT_TRUE(opened.ok()) << opened.status().ToString();
    controller_ = std::move(*opened);
    ASSERT_TRUE(controller_->info().has_stage);
  }
  std::unique_ptr<Turntable> Open(const TurntableOptions& o) {
    auto table = OpenTurntable(o, controller_.get());
    EXPECT_TRUE(table.ok()) << table.status().ToString();
    return table.ok() ? std::move(*table) : nullptr;
  }
  static TurntableOptions Fast() {
    TurntableOptions o;
    o.kind = "controller";
    o.max_speed_deg_s = 180;
    o.accel_deg_s2 = 720;
    o.home_speed_deg_s = 90;
    return o;
  }

  std::unique_ptr<firmware::LightSim> sim_;
  std::unique_ptr<LightController> controller_;
};

TEST_F(TurntableSimTest, AnglesMatchThePulsesCountedOnThePins) {
  Start();
  auto table = Open(Fast());
  ASSERT_TRUE(table);
  ASSERT_TRUE(table->Home().ok());
  EXPECT_EQ(sim_->StageSteps(), 0);
  for (const double angle : {45.0, 120.0, -30.0, 359.9, 0.0}) {
    auto at = table->MoveTo(angle);
    ASSERT_TRUE(at.ok()) << at.status().ToString();
    EXPECT_EQ(at->steps, sim_->StageSteps()) << angle;
    EXPECT_NEAR(at->angle_deg, angle, 360.0 / 3200 / 2) << "within half a step";
  }
}

TEST_F(TurntableSimTest, HomingTimeoutSaysSoAndTheMotorIsOff) {
  Start(3000);  // 3000 steps from the switch at 400 steps/s: 7.5 s
  TurntableOptions o = Fast();
  o.home_speed_deg_s = 45;
  o.home_timeout_s = 0.5;
  auto table = Open(o);
  ASSERT_TRUE(table);
  const Status homed = table->Home();
  EXPECT_EQ(homed.code(), StatusCode::kDeviceError);
  EXPECT_NE(homed.message().find("homing failed: homing timed out"), std::string::npos) << homed.message();
  EXPECT_NE(homed.message().find("the motor is off"), std::string::npos);
  EXPECT_FALSE(sim_->stage_enabled());
  const int64_t at = sim_->StageSteps();
  std::this_thread::sleep_for(milliseconds(200));
  EXPECT_EQ(sim_->StageSteps(), at);
}

TEST_F(TurntableSimTest, AMoveWhileALedIsLitIsRefusedAndNothingTurns) {
  Start();
  auto table = Open(Fast());
  ASSERT_TRUE(table);
  ASSERT_TRUE(table->Home().ok());
  ASSERT_TRUE(controller_->Light(5).ok());
  auto moved = table->MoveTo(90);
  EXPECT_EQ(moved.status().code(), StatusCode::kDeviceError);
  EXPECT_NE(moved.status().message().find("a LED is lit or armed (no motion during an exposure)"), std::string::npos)
      << moved.status().message();
  EXPECT_EQ(sim_->StageSteps(), 0);
  EXPECT_EQ(sim_->LitChannel(), 5);
  ASSERT_TRUE(controller_->AllOff().ok());
  EXPECT_TRUE(table->MoveTo(90).ok());
}

TEST_F(TurntableSimTest, TheLineDyingMidMoveStopsTheMotor) {
  Start();
  auto table = Open(Fast());
  ASSERT_TRUE(table);
  ASSERT_TRUE(table->Home().ok());
  // A full turn takes about 2.5 s; 300 ms into it the host's bytes stop reaching the controller.
  auto move = std::async(std::launch::async, [&] { return table->MoveTo(360); });
  std::this_thread::sleep_for(milliseconds(300));
  sim_->SetLineNoise({0.0, 1.0}, {});
  const auto result = move.get();
  EXPECT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), StatusCode::kTimeout) << result.status().ToString();
  EXPECT_NE(result.status().message().find(sim_->pty_name()), std::string::npos) << result.status().message();
  EXPECT_NE(result.status().message().find("lost the controller during the move to 360.000 deg"), std::string::npos)
      << result.status().message();
  // The driver gave up after its attempts (4 x 200 ms); the firmware's comms watchdog (1 s after
  // the last frame it heard) switches the motor off.
  std::this_thread::sleep_for(milliseconds(1200));
  EXPECT_FALSE(sim_->stage_enabled());
  const int64_t at = sim_->StageSteps();
  EXPECT_GT(at, 0);
  EXPECT_LT(at, 3200);
  std::this_thread::sleep_for(milliseconds(200));
  EXPECT_EQ(sim_->StageSteps(), at);
  // The line back: the controller says why it stopped, and refuses to move before homing again.
  sim_->SetLineNoise({}, {});
  auto report = controller_->GetStageStatus();
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  EXPECT_EQ(report->last_result_name, "stopped: the host fell silent");
  EXPECT_FALSE(report->homed);
  auto again = table->MoveTo(90);
  EXPECT_NE(again.status().message().find("not homed"), std::string::npos) << again.status().message();
  std::printf("[measured] line lost 300 ms into a turn: the motor stopped at step %lld of 3200\n",
              static_cast<long long>(at));
}

}  // namespace
}  // namespace m23
