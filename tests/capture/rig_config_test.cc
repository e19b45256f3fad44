// Rig profiles: the shipped ones load, and each kind of mistake is named by file, line and field.
#include "capture/rig_config.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "tests/testing/testing.h"

namespace m23 {
namespace {

const std::string kConfigDir = std::string(M23_SOURCE_DIR) + "/config/";

TEST(RigConfig, ShippedProfilesLoad) {
  auto virtual_rig = LoadRigConfig(kConfigDir + "virtual-rig.toml");
  ASSERT_TRUE(virtual_rig.ok()) << virtual_rig.status().message();
  EXPECT_TRUE(virtual_rig->is_virtual);
  EXPECT_EQ(virtual_rig->capture.views, 3);
  ASSERT_EQ(virtual_rig->lights.size(), 24u);  // two rings of 12
  EXPECT_EQ(virtual_rig->virtual_scene->rings.size(), 2u);
  ASSERT_TRUE(virtual_rig->intrinsics.has_value());
  EXPECT_EQ(virtual_rig->intrinsics->fx, 2400);
  // Nominal direction of LED 0 (inner ring, +x): from the object centre (0, 0, 0.6) to (0.25, 0, 0.1).
  const Eigen::Vector3d expected = Eigen::Vector3d(0.25, 0, -0.5).normalized();
  ASSERT_TRUE(virtual_rig->lights[0].nominal_direction.has_value());
  EXPECT_LT((*virtual_rig->lights[0].nominal_direction - expected).norm(), 1e-12);
  ASSERT_TRUE(virtual_rig->lights[0].nominal_position.has_value());  // recorded in each session
  EXPECT_LT((*virtual_rig->lights[0].nominal_position - Eigen::Vector3d(0.25, 0, 0.1)).norm(), 1e-12);
  EXPECT_EQ(virtual_rig->camera_settings.size(), 3u);
  EXPECT_NE(std::find(virtual_rig->camera_settings.begin(), virtual_rig->camera_settings.end(),
                      std::pair<std::string, std::string>("shutter", "1/30")),
            virtual_rig->camera_settings.end());

  auto ring = LoadRigConfig(kConfigDir + "led-ring-32.toml");
  ASSERT_TRUE(ring.ok()) << ring.status().message();
  EXPECT_EQ(ring->lights.size(), 32u);
  EXPECT_FALSE(ring->virtual_scene.has_value());  // a real rig carries no virtual scene
  EXPECT_EQ(ring->controller.usb_vid, 0x2341);
  EXPECT_EQ(ring->capture.view_names.size(), 8u);
  ASSERT_TRUE(ring->intrinsics.has_value());
  EXPECT_NEAR(ring->intrinsics->fx, 100.0 / 36.0 * 5760, 1e-9);  // focal_mm / sensor_width_mm * width

  auto handheld = LoadRigConfig(kConfigDir + "handheld-flash.toml");
  ASSERT_TRUE(handheld.ok()) << handheld.status().message();
  EXPECT_FALSE(handheld->use_controller);
  ASSERT_EQ(handheld->lights.size(), 24u);
  EXPECT_EQ(handheld->lights[3].kind, LightKind::kHandheld);
  EXPECT_EQ(handheld->lights[3].channel, 3);  // the exposure's index: the session's channel
  EXPECT_EQ(handheld->spheres.mirror_count, 2);
  auto virtual_handheld = LoadRigConfig(kConfigDir + "virtual-handheld.toml");
  ASSERT_TRUE(virtual_handheld.ok()) << virtual_handheld.status().message();
  EXPECT_TRUE(virtual_handheld->is_virtual);
  EXPECT_TRUE(virtual_handheld->use_controller);  // the flash's sync cord is on it
  EXPECT_EQ(virtual_handheld->handheld_trigger_channel, 40);
  EXPECT_EQ(virtual_handheld->virtual_scene->flash_channel, 40);
  EXPECT_EQ(virtual_handheld->lights.size(), 16u);
  EXPECT_EQ(virtual_handheld->capture.views, 2);
  EXPECT_EQ(virtual_handheld->stage.kind, "controller");
  auto near_light = LoadRigConfig(kConfigDir + "virtual-near-light.toml");
  ASSERT_TRUE(near_light.ok()) << near_light.status().message();
  EXPECT_EQ(near_light->capture.highlight_shutter, "1/8000");
  EXPECT_EQ(near_light->spheres.mirror_count, 2);
  EXPECT_EQ(near_light->virtual_scene->spheres.size(), 3u);
  EXPECT_EQ(near_light->lights.size(), 24u);
}

// The error for `text` (a whole rig file), or "" when it loads.
std::string ErrorOf(const std::string& text) {
  auto rig = ParseRigConfig(text, "rig.toml");
  return rig.ok() ? "" : rig.status().message();
}

const char* kMinimal = R"(
[rig]
name = "t"
[lights]
channels = [0, 1, 2]
[lights.controller]
kind = "fake"
)";

TEST(RigConfig, HighlightShutterIsChecked) {
  const std::string base = std::string(kMinimal) + "[camera.settings]\nshutter = \"1/30\"\n";
  EXPECT_EQ(ErrorOf(base + "[capture]\nhighlight_shutter = \"1/8000\"\n"), "");
  EXPECT_EQ(ErrorOf(base + "[capture]\nhighlight_shutter = \"quick\"\n"),
            "rig.toml: capture.highlight_shutter: shutter speed 'quick': expected e.g. 1/60, 0.5 or 2s");
  EXPECT_EQ(ErrorOf(base + "[capture]\nhighlight_shutter = \"1/15\"\n"),
            "rig.toml: capture.highlight_shutter: '1/15' must be shorter than the lit frames' shutter '1/30'");
  EXPECT_NE(ErrorOf(std::string(kMinimal) + "[camera.settings]\nshutter = \"bulb\"\n[capture]\nhighlight_shutter = "
                                            "\"1/8000\"\n")
                .find("capture.highlight_shutter: the lit frames' shutter (the camera settings' shutter) must be a "
                      "shutter speed to compare with: shutter speed 'bulb'"),
            std::string::npos);
  EXPECT_NE(ErrorOf(std::string(kMinimal) + "[capture]\nhighlight_shutter = \"1/8000\"\n")
                .find("capture.highlight_shutter: '1/8000' needs the lit frames' shutter in the camera settings"),
            std::string::npos);
  EXPECT_NE(ErrorOf(base + "[capture]\nhighlight_shutter = \"1/8000\"\n[spheres]\nmirror_count = 0\n")
                .find("capture.highlight_shutter: highlight frames are for the mirror spheres"),
            std::string::npos);
  const std::string handheld =
      "[rig]\nname = \"t\"\n[camera.settings]\nshutter = \"1/30\"\n[lights]\nmode = \"handheld\"\ncount = 4\n"
      "[capture]\nhighlight_shutter = \"1/8000\"\n";
  EXPECT_NE(ErrorOf(handheld).find("capture.highlight_shutter: highlight frames need LEDs"), std::string::npos)
      << ErrorOf(handheld);
}

TEST(RigConfig, MistakesAreNamedByFileLineAndField) {
  EXPECT_EQ(ErrorOf(kMinimal), "");
  EXPECT_EQ(ErrorOf(std::string(kMinimal) + "[capture]\nviews = \"two\"\n"),
            "rig.toml:9:9: field 'capture.views': expected an integer, got a string ('two')");
  EXPECT_EQ(ErrorOf(std::string(kMinimal) + "[capture]\nveiws = 2\n"), "rig.toml:9:9: unknown field 'capture.veiws'");
  EXPECT_NE(ErrorOf(std::string(kMinimal) + "[capture]\nviews = 0\n").find("capture.views: must be >= 1, got 0"),
            std::string::npos);
  EXPECT_NE(ErrorOf(std::string(kMinimal) + "[capture]\nmax_saturated_fraction = 1.5\n")
                .find("capture.max_saturated_fraction: must be in [0, 1], got 1.5"),
            std::string::npos);
  EXPECT_NE(ErrorOf("[lights]\nchannels = [0, 64]\n[lights.controller]\nkind = \"fake\"\n").find("64 is not a channel"),
            std::string::npos);
  EXPECT_NE(ErrorOf("[lights]\nchannels = [3, 3]\n").find("channel 3 appears twice"), std::string::npos);
  EXPECT_NE(ErrorOf("[lights]\nmode = \"strobe\"\nchannels = [1]\n").find("lights.mode"), std::string::npos);
  EXPECT_NE(ErrorOf("[lights]\nmode = \"handheld\"\n").find("lights.count"), std::string::npos);
  // A count that would allocate a billion lights (found by tests/fuzz).
  EXPECT_NE(ErrorOf("[lights]\nmode = \"handheld\"\ncount = 1234413758\n")
                .find("lights.count: expected the number of "
                      "flash exposures (1 to 1000)"),
            std::string::npos);
  EXPECT_NE(ErrorOf("[lights]\n").find("give the channels"), std::string::npos);
  EXPECT_NE(ErrorOf(std::string(kMinimal) + "[camera]\nbusy_retries = -1\n")
                .find("camera.busy_retries: must be >= 0, got -1"),
            std::string::npos);
  EXPECT_NE(ErrorOf(std::string(kMinimal) + "attempts = 0\n").find("lights.controller.attempts: must be >= 1, got 0"),
            std::string::npos);
  EXPECT_NE(ErrorOf(std::string(kMinimal) + "[intrinsics]\nwidth = 100\nheight = 100\nfocal_mm = 50\n")
                .find("sensor_width_mm"),
            std::string::npos);
  EXPECT_NE(ErrorOf(std::string(kMinimal) + "[spheres]\nmin_radius_px = 50\nmax_radius_px = 40\n")
                .find("spheres.max_radius_px: expected > min_radius_px"),
            std::string::npos);
  EXPECT_NE(ErrorOf(std::string(kMinimal) + "[spheres]\nmatte_radius_m = -0.01\n")
                .find("spheres.matte_radius_m: must be >= 0, got -0.01"),
            std::string::npos);
  EXPECT_NE(ErrorOf(std::string(kMinimal) + "[[spheres.hint]]\nkind = \"chrome\"\ncenter_px = [1, 2]\nradius_px = 3\n")
                .find("spheres.hint[0].kind"),
            std::string::npos);
}

TEST(RigConfig, VirtualRigFieldsAreCheckedToo) {
  const std::string base = "[rig]\nvirtual = true\n[lights.controller]\nkind = \"serial\"\n";
  EXPECT_NE(ErrorOf(base).find("no [virtual] table"), std::string::npos);
  const std::string stage = "[stage]\nkind = \"controller\"\n";
  EXPECT_EQ(ErrorOf(base + stage + "[virtual]\nviews = 3\n"), "");
  // Its views are turned by its turntable, whose steps per turn the simulation and [stage] share.
  EXPECT_NE(ErrorOf(base + "[virtual]\nviews = 3\n").find("stage.kind: the virtual rig's 3 views need its turntable"),
            std::string::npos);
  EXPECT_NE(ErrorOf(base + stage + "steps_per_rev = 6400\n[virtual]\nviews = 3\n")
                .find("stage.steps_per_rev (6400) differs from the simulated turntable's "
                      "virtual.turntable_steps_per_rev (3200)"),
            std::string::npos);
  EXPECT_NE(ErrorOf(base + stage + "max_speed_deg_s = 1000\n[virtual]\n")
                .find("stage.max_speed_deg_s: 1000 is 8889 "
                      "steps/s at 3200 steps per turn"),
            std::string::npos)
      << ErrorOf(base + stage + "max_speed_deg_s = 1000\n[virtual]\n");
  EXPECT_NE(ErrorOf(base + "[stage]\nkind = \"belt\"\n[virtual]\n").find("stage.kind"), std::string::npos);
  // The virtual hand-held flash fires through the controller, on the scene's flash channel.
  const std::string handheld = "[lights]\nmode = \"handheld\"\ncount = 4\n";
  EXPECT_NE(ErrorOf(base + handheld + "[virtual]\nviews = 1\nflash_channel = 40\n").find("lights.trigger_channel"),
            std::string::npos);
  EXPECT_EQ(ErrorOf(base + "[lights]\nmode = \"handheld\"\ncount = 4\ntrigger_channel = 40\n[virtual]\nviews = "
                           "1\nflash_channel = 40\n"),
            "");
  EXPECT_NE(ErrorOf(base + "[virtual]\nviews = 1\nflash_channel = 3\n").find("channel 3 is already used"),
            std::string::npos);
  EXPECT_NE(ErrorOf(base + stage + "[capture]\nviews = 2\n[virtual]\nviews = 3\n").find("differs from virtual.views"),
            std::string::npos);
  EXPECT_NE(ErrorOf(base + "[virtual]\nfocal_px = -1\n").find("virtual.focal_px"), std::string::npos);
  // A mesh that is not there is said when the profile is read (rig doctor), not mid-capture.
  EXPECT_NE(ErrorOf(base + "[virtual]\nobject = \"/nonexistent/bunny.ply\"\n")
                .find("virtual.object: not one of cube, sphere, bumpy, vase, and /nonexistent/bunny.ply: no such file"),
            std::string::npos)
      << ErrorOf(base + "[virtual]\nobject = \"/nonexistent/bunny.ply\"\n");
  EXPECT_NE(
      ErrorOf(base + "[[virtual.spheres]]\nkind = \"matte\"\ncenter_m = [0, 0]\n").find("virtual.spheres[0].center_m"),
      std::string::npos);
  EXPECT_NE(ErrorOf(base + "[virtual]\n[[virtual.spheres]]\nkind = \"matte\"\nradius = 0.01\n")
                .find("unknown field 'virtual.spheres[0].radius'"),
            std::string::npos);
}

}  // namespace
}  // namespace m23
