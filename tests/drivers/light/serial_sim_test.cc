// The real serial driver against the real firmware ELF running in simavr (label firmware-sim).
#include <gtest/gtest.h>

#include <thread>

#include "drivers/light/internal/serial_light_controller.h"
#include "drivers/light/light_controller.h"
#include "firmware/sim/light_sim.h"

namespace m23 {
namespace {

using std::chrono::milliseconds;

class SerialSimTest : public ::testing::Test {
 protected:
  void SetUp() override {
    firmware::LightSimOptions options;
    options.firmware_elf = M23_FIRMWARE_ELF;
    std::string error;
    sim_ = firmware::LightSim::Create(options, &error);
    ASSERT_NE(sim_, nullptr) << error;
    sim_->Start();
    std::this_thread::sleep_for(milliseconds(50));  // past the boot banner
  }

  StatusOr<std::unique_ptr<LightController>> Open(int keepalive_ms = 300, int attempts = 4) {
    LightControllerOptions options;
    options.attempts = attempts;
    options.port = sim_->pty_name();
    options.banner_timeout_ms = 0;  // a pty has no DTR: the simulated controller does not reset
    options.keepalive_ms = keepalive_ms;
    return OpenLightController(options);
  }

  std::unique_ptr<firmware::LightSim> sim_;
};

TEST_F(SerialSimTest, HandshakeReportsTheFirmware) {
  auto c = Open();
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_EQ((*c)->info().protocol_version, 1);
  EXPECT_EQ((*c)->info().channel_count, 64);
  EXPECT_TRUE((*c)->info().has_xsync);
  EXPECT_FALSE((*c)->info().firmware_version.empty());
}

TEST_F(SerialSimTest, EachChannelLightsItsPinAndNoOther) {
  auto c = Open();
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  for (int channel = 0; channel < (*c)->info().channel_count; ++channel) {
    ASSERT_TRUE((*c)->Light(channel).ok()) << channel;
    // The ACK leaves after the shift register is latched.
    ASSERT_EQ(sim_->LitChannel(), channel);
    ASSERT_EQ(sim_->LitMask(), uint64_t{1} << channel);
  }
  ASSERT_TRUE((*c)->AllOff().ok());
  EXPECT_EQ(sim_->LitChannel(), -1);
  EXPECT_EQ((*c)->Light(64).code(), StatusCode::kInvalidInput);
}

TEST_F(SerialSimTest, KeepAliveHoldsALightPastTheCommsWatchdog) {
  auto c = Open(/*keepalive_ms=*/300);
  ASSERT_TRUE(c.ok());
  ASSERT_TRUE((*c)->Light(7).ok());
  std::this_thread::sleep_for(milliseconds(2500));  // 2.5 x the 1 s comms watchdog
  EXPECT_EQ(sim_->LitChannel(), 7);
  ASSERT_TRUE((*c)->AllOff().ok());
}

TEST_F(SerialSimTest, WithoutKeepAliveTheWatchdogCutsTheLight) {
  auto c = Open(/*keepalive_ms=*/0);
  ASSERT_TRUE(c.ok());
  ASSERT_TRUE((*c)->Light(9).ok());
  std::this_thread::sleep_for(milliseconds(1500));
  EXPECT_EQ(sim_->LitChannel(), -1);
  auto status = (*c)->GetStatus();
  ASSERT_TRUE(status.ok());
  EXPECT_NE(std::find(status->fault_names.begin(), status->fault_names.end(), "comms timeout"),
            status->fault_names.end());
}

TEST_F(SerialSimTest, CorruptedFramesAreRetried) {
  // One byte in 60 gets a flipped bit on the way to the firmware: about one request in ten
  // (7 bytes on the wire) arrives corrupted and must be resent. Six attempts make a failure of
  // all of them (1e-6 per request) negligible over the 100 requests.
  auto c = Open(/*keepalive_ms=*/300, /*attempts=*/6);
  ASSERT_TRUE(c.ok());
  sim_->SetLineNoise({.flip_probability = 1.0 / 60}, {});
  for (int i = 0; i < 100; ++i) {
    const int channel = (i * 7) % 64;
    {
      const Status s = (*c)->Light(channel);
      ASSERT_TRUE(s.ok()) << "request " << i << ": " << s.ToString();
    }
    ASSERT_EQ(sim_->LitChannel(), channel);
  }
  sim_->SetLineNoise({}, {});
  auto status = (*c)->GetStatus();
  ASSERT_TRUE(status.ok());
  EXPECT_NE(std::find(status->fault_names.begin(), status->fault_names.end(), "frame error"), status->fault_names.end())
      << "the noise did reach the firmware";
  EXPECT_GT(status->resends, 0) << "and the driver sent the corrupted requests again";
}

TEST_F(SerialSimTest, ResetMidSessionIsDetectedAndRecovered) {
  auto c = Open();
  ASSERT_TRUE(c.ok());
  const uint32_t boots = (*c)->info().boot_count;
  ASSERT_TRUE((*c)->Light(5).ok());
  sim_->Reset();
  std::this_thread::sleep_for(milliseconds(100));
  EXPECT_EQ(sim_->LitChannel(), -1);  // a reset turns everything off
  ASSERT_TRUE((*c)->Light(6).ok());
  EXPECT_EQ(sim_->LitChannel(), 6);
  auto status = (*c)->GetStatus();
  ASSERT_TRUE(status.ok());
  EXPECT_EQ(status->resets_seen, 1);
  EXPECT_EQ((*c)->info().boot_count, boots + 1);
}

}  // namespace
}  // namespace m23
