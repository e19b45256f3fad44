// ParseRigConfig on arbitrary TOML: no crash; an error names the source.
#include <cstddef>
#include <cstdint>

#include "capture/rig_config.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const m23::StatusOr<m23::RigConfig> rig =
      m23::ParseRigConfig(std::string(reinterpret_cast<const char*>(data), size), "fuzz.toml");
  if (!rig.ok() && rig.status().message().find("fuzz.toml") == std::string::npos) {
    m23::fuzz::Fail("the error does not name the file: " + rig.status().message());
  }
  return 0;
}
