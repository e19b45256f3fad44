#include "drivers/light/fake_light_controller.h"

#include <gtest/gtest.h>

namespace m23 {
namespace {

TEST(FakeLightController, OneChannelAtATimeAndFailures) {
  auto opened = OpenLightController({.kind = "fake", .fake_channels = 8});
  ASSERT_TRUE(opened.ok());
  auto* fake = dynamic_cast<FakeLightController*>(opened->get());
  ASSERT_NE(fake, nullptr);
  EXPECT_EQ(fake->info().channel_count, 8);
  ASSERT_TRUE(fake->Light(3).ok());
  ASSERT_TRUE(fake->Light(5).ok());
  EXPECT_EQ(fake->lit_channel(), 5);
  EXPECT_EQ(fake->Light(8).code(), StatusCode::kInvalidInput);
  EXPECT_EQ(fake->lit_channel(), 5);
  fake->FailNext(1, Timeout("simulated"));
  EXPECT_EQ(fake->AllOff().code(), StatusCode::kTimeout);
  EXPECT_EQ(fake->lit_channel(), 5);  // the failed call changed nothing
  ASSERT_TRUE(fake->AllOff().ok());
  EXPECT_EQ(fake->lit_channel(), -1);
  EXPECT_EQ(fake->calls(), (std::vector<std::string>{"light 3", "light 5", "light 8", "off", "off"}));
}

TEST(LightControllerOptions, ErrorsNameTheField) {
  LightControllerOptions o;
  o.kind = "usb";
  EXPECT_EQ(o.Check().message(), "kind: must be 'serial' or 'fake', got 'usb'");
  o = {};
  o.attempts = 0;
  EXPECT_EQ(o.Check().message(), "attempts: must be >= 1, got 0");
}

}  // namespace
}  // namespace m23
