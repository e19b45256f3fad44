// The turntable driver's arithmetic and its handling of failures, on the in-process fake
// controller (its stage reaches the target at the next status, or fails as told).
#include "drivers/stage/turntable.h"

#include <gtest/gtest.h>

#include "drivers/light/fake_light_controller.h"

namespace m23 {
namespace {

TEST(TurntableOptions, AnglesLandOnWholeStepsAndSpeedsAreCheckedInSteps) {
  TurntableOptions o;
  o.kind = "controller";
  EXPECT_TRUE(o.Check().ok());
  EXPECT_EQ(o.StepsOf(45), 400);
  EXPECT_EQ(o.StepsOf(-0.05), 0);   // nearest step (0.1125 degrees each)
  EXPECT_EQ(o.StepsOf(120), 1067);  // 1066.67 rounds up
  EXPECT_DOUBLE_EQ(o.DegreesOf(1067), 120.0375);
  const std::vector<double> eight = o.ViewAngles(8);
  ASSERT_EQ(eight.size(), 8u);
  for (int v = 0; v < 8; ++v) EXPECT_DOUBLE_EQ(eight[v], 45.0 * v);
  EXPECT_DOUBLE_EQ(o.ViewAngles(3)[2], o.DegreesOf(2133));  // 240 degrees is 2133.33 steps
  auto motion = o.Motion();
  ASSERT_TRUE(motion.ok());
  EXPECT_EQ(motion->max_speed_sps, 800);  // 90 deg/s at 3200 steps per turn
  EXPECT_EQ(motion->accel_sps2, 1600);
  EXPECT_EQ(motion->home_timeout_ms, 20000);

  o.max_speed_deg_s = 600;  // 5333 steps/s: beyond the firmware's 5000
  EXPECT_NE(o.Check().message().find("stage.max_speed_deg_s: 600 is 5333 steps/s at 3200 steps per turn"),
            std::string::npos)
      << o.Check().message();
  o.max_speed_deg_s = 90;
  o.accel_deg_s2 = 5;  // 44 steps/s^2
  EXPECT_NE(o.Check().message().find("stage.accel_deg_s2"), std::string::npos);
  o.accel_deg_s2 = 180;
  o.kind = "belt";
  EXPECT_NE(o.Check().message().find("kind"), std::string::npos);
}

TEST(Turntable, FakeHomesMovesAndSaysWhyAMotionFailed) {
  FakeLightController controller(8);
  TurntableOptions o;
  o.kind = "controller";
  o.poll_ms = 5;
  auto table = OpenTurntable(o, &controller);
  ASSERT_TRUE(table.ok()) << table.status().ToString();
  // Not homed: the controller refuses, the error says so.
  auto early = (*table)->MoveTo(45);
  EXPECT_EQ(early.status().code(), StatusCode::kDeviceError);
  EXPECT_NE(early.status().message().find("not homed"), std::string::npos) << early.status().message();

  ASSERT_TRUE((*table)->Home().ok());
  auto at = (*table)->MoveTo(90);
  ASSERT_TRUE(at.ok()) << at.status().ToString();
  EXPECT_EQ(at->steps, 800);
  EXPECT_DOUBLE_EQ(at->angle_deg, 90);
  EXPECT_EQ(controller.stage_position(), 800);

  // A LED lit: the move is refused and nothing turns.
  ASSERT_TRUE(controller.Light(2).ok());
  auto lit = (*table)->MoveTo(180);
  EXPECT_EQ(lit.status().code(), StatusCode::kDeviceError);
  EXPECT_NE(lit.status().message().find("LED is lit or armed"), std::string::npos) << lit.status().message();
  EXPECT_EQ(controller.stage_position(), 800);
  ASSERT_TRUE(controller.AllOff().ok());

  // The controller stops a move short (its comms watchdog): the error says where and why.
  controller.FailNextMotion(4, 300);
  auto cut = (*table)->MoveTo(180);
  EXPECT_EQ(cut.status().code(), StatusCode::kDeviceError);
  EXPECT_NE(cut.status().message().find("ended at 146.250 deg (step 1300): stopped: the host fell silent"),
            std::string::npos)
      << cut.status().message();

  controller.FailNextMotion(2);
  const Status home = (*table)->Home();
  EXPECT_EQ(home.code(), StatusCode::kDeviceError);
  EXPECT_NE(home.message().find("homing failed: homing timed out"), std::string::npos) << home.message();
}

TEST(Turntable, KindNoneHasNothingToOpenAndControllerNeedsOne) {
  TurntableOptions o;
  EXPECT_EQ(OpenTurntable(o, nullptr).status().code(), StatusCode::kInvalidInput);
  o.kind = "controller";
  EXPECT_NE(OpenTurntable(o, nullptr).status().message().find("needs the light controller"), std::string::npos);
  o.kind = "fake";
  auto fake = OpenTurntable(o, nullptr);
  ASSERT_TRUE(fake.ok());
  ASSERT_TRUE((*fake)->Home().ok());
  EXPECT_EQ((*fake)->MoveTo(-45)->steps, -400);
}

}  // namespace
}  // namespace m23
