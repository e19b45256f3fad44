// The geometry of an LED ring around the lens: where each LED is in the camera frame. Real rig
// profiles (`[[lights.ring]]`) and the virtual rig's scene use the same one.
#pragma once

#include <Eigen/Core>
#include <string>

#include "core/config.h"
#include "core/status.h"

namespace m23 {

/// A ring of LEDs centred on the camera's optical axis, facing the object.
struct LedRing {
  int count = 12;          ///< LEDs on the ring (> 0).
  int first_channel = 0;   ///< Channel of the first LED; the others follow.
  double radius_m = 0.25;  ///< Ring radius about the optical axis, m (> 0).
  double z_m = 0.15;       ///< Ring plane's z in the camera frame (>= 0: in front of the lens), m.
  double phase_deg = 0;    ///< Angle of the first LED from +x toward +y (image down), degrees.

  /// Position of LED `k` (0-based) of the ring in the camera frame, m.
  Eigen::Vector3d Position(int k) const;
  /// Reads the fields above from one `[[...ring]]` table (Check() is not called).
  void ReadConfig(ConfigSection section);

  Status Check(const std::string& field) const;
};

}  // namespace m23
