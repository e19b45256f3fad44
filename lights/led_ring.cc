#include "lights/led_ring.h"

#include <cmath>
#include <numbers>

namespace m23 {

Eigen::Vector3d LedRing::Position(int k) const {
  const double angle = (phase_deg + 360.0 * k / count) * std::numbers::pi / 180.0;
  return Eigen::Vector3d(radius_m * std::cos(angle), radius_m * std::sin(angle), z_m);
}

void LedRing::ReadConfig(ConfigSection s) {
  s.Read("count", &count);
  s.Read("first_channel", &first_channel);
  s.Read("radius_m", &radius_m);
  s.Read("z_m", &z_m);
  s.Read("phase_deg", &phase_deg);
}

Status LedRing::Check(const std::string& field) const {
  if (count <= 0) return InvalidInput(field + ".count: expected > 0, got " + std::to_string(count));
  if (first_channel < 0 || first_channel + count > 64) {
    return InvalidInput(field + ".first_channel: channels " + std::to_string(first_channel) + ".." +
                        std::to_string(first_channel + count - 1) + " do not fit the controller's 0..63");
  }
  if (!(radius_m > 0) || !std::isfinite(radius_m)) return InvalidInput(field + ".radius_m: expected > 0");
  if (!(z_m >= 0) || !std::isfinite(z_m)) return InvalidInput(field + ".z_m: expected >= 0");
  if (!std::isfinite(phase_deg)) return InvalidInput(field + ".phase_deg: expected a finite angle");
  return Status::Ok();
}

}  // namespace m23
