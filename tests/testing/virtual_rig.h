// Small virtual-rig profiles for tests: the default rig's two LED rings and camera settings, a
// fast turntable on the controller, with the lights, views and [virtual] scene each test chooses,
// so that a session takes seconds.
#pragma once

#include <string>

namespace m23::testing {

/// A whole rig profile: `channels` like "[0, 3, 12, 18]", `views`, the `[virtual]` table's
/// fields (`virtual_fields`, TOML lines), and `extra_tables` (e.g. a [spheres] table) placed before it.
inline std::string SmallVirtualRig(const std::string& channels, int views, const std::string& virtual_fields,
                                   const std::string& extra_tables = "") {
  return R"([rig]
name = "small virtual rig"
virtual = true
[camera]
capture_timeout_ms = 60000
[camera.settings]
iso = "100"
shutter = "1/30"
image_format = "RAW"
[lights]
mode = "led"
channels = )" +
         channels +
         R"(
[lights.controller]
kind = "serial"
banner_timeout_ms = 0
reply_timeout_ms = 300
[[lights.ring]]
count = 12
first_channel = 0
radius_m = 0.25
z_m = 0.1
[[lights.ring]]
count = 12
first_channel = 12
radius_m = 0.45
z_m = 0.3
phase_deg = 15
[stage]
kind = "controller"
max_speed_deg_s = 360
accel_deg_s2 = 1440
home_speed_deg_s = 180
[capture]
views = )" +
         std::to_string(views) + "\n" + extra_tables + "[virtual]\n" + virtual_fields;
}

/// The rig the processing tests capture on: 8 LEDs, 2 views of the bumpy object at 480x360, a
/// mirror and a matte sphere in the frame (a session in about 10 s, processed in about 7 s).
inline std::string ProcessingTestRig() {
  return SmallVirtualRig(
      "[0, 3, 6, 9, 12, 15, 18, 21]", 2,
      "object = \"bumpy\"\nobject_level = 4\nwidth_px = 480\nheight_px = 360\nfocal_px = 1125\nsamples_per_pixel = 2\n",
      "[spheres]\nmirror_radius_m = 0.0125\nmatte_radius_m = 0.0125\nmin_radius_px = 10\nmax_radius_px = 40\n");
}

}  // namespace m23::testing
