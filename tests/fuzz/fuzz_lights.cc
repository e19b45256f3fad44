// ReadLightFile on arbitrary bytes in each of its formats (the first byte picks one): no crash;
// lights it accepts have finite unit directions.
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "lights/lights.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  static const char* kNames[] = {"lights.json", "lights.lp", "dili/light_directions.txt", "lights.txt"};
  const std::string name = kNames[data[0] % 4];
  const std::string body(reinterpret_cast<const char*>(data + 1), size - 1);
  const auto path = m23::fuzz::WriteScratch(name, body);
  if (name.rfind("dili/", 0) == 0) m23::fuzz::WriteScratch("dili/light_intensities.txt", body);
  const m23::StatusOr<m23::LightSet> lights = m23::ReadLightFile(path);
  if (lights.ok()) {
    for (const m23::Light& light : lights->lights) {
      if (!light.direction.allFinite() || std::abs(light.direction.norm() - 1) > 1e-6) {
        m23::fuzz::Fail(name + ": an accepted light direction is not a finite unit vector");
      }
    }
  }
  return 0;
}
