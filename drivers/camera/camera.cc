#include "drivers/camera/camera.h"

#include <cmath>
#include <cstdlib>
#include <map>

#include "drivers/camera/fake_camera.h"
#include "drivers/camera/internal/gphoto2_camera.h"

namespace m23 {

const std::vector<std::string>& LogicalSettingNames() {
  static const std::vector<std::string> kNames = {"iso", "shutter", "aperture", "image_format", "capture_target"};
  return kNames;
}

StatusOr<double> ParseShutterSpeed(const std::string& value) {
  std::string v = value;
  if (!v.empty() && v.back() == 's') v.pop_back();
  try {
    size_t used = 0;
    double seconds = 0;
    if (const size_t slash = v.find('/'); slash != std::string::npos) {
      const double num = std::stod(v.substr(0, slash), &used);
      if (used != slash) throw std::invalid_argument(v);
      const std::string den_text = v.substr(slash + 1);
      const double den = std::stod(den_text, &used);
      if (used != den_text.size() || den <= 0) throw std::invalid_argument(v);
      seconds = num / den;
    } else {
      seconds = std::stod(v, &used);
      if (used != v.size()) throw std::invalid_argument(v);
    }
    if (!(seconds > 0) || !std::isfinite(seconds)) throw std::invalid_argument(v);
    return seconds;
  } catch (const std::exception&) {
    return InvalidInput("shutter speed '" + value + "': expected e.g. 1/60, 0.5 or 2s");
  }
}

std::string VirtualCamlibsDir() {
  if (const char* env = std::getenv("M23_VCAM_CAMLIBS"); env && *env) return env;
  return M23_VCAM_CAMLIBS_DIR;
}

const std::vector<std::string>& WidgetNamesFor(const std::string& logical_name) {
  // Widget names as libgphoto2's camlibs publish them (ptp2 for Canon, Nikon, Sony, Fuji...).
  static const std::map<std::string, std::vector<std::string>> kWidgets = {
      {"iso", {"iso", "isospeed"}},
      {"shutter", {"shutterspeed2", "shutterspeed", "exposuretime"}},  // Nikon: shutterspeed2 reads "1/125"
      {"aperture", {"aperture", "f-number", "fnumber"}},
      {"image_format", {"imageformat", "imagequality", "imagesize"}},
      {"capture_target", {"capturetarget"}},
  };
  static const std::vector<std::string> kNone;
  auto it = kWidgets.find(logical_name);
  return it == kWidgets.end() ? kNone : it->second;
}

Status CameraOptions::Check() const {
  M23_RETURN_IF_ERROR(CheckOptionFields(*this).InTable("camera"));
  if (busy_backoff_max_ms < busy_backoff_ms) {
    return InvalidInput("camera.busy_backoff_max_ms: must be >= busy_backoff_ms (" + std::to_string(busy_backoff_ms) +
                        "), got " + std::to_string(busy_backoff_max_ms));
  }
  for (const std::string& port : extra_ports) {
    if (port.find(':') == std::string::npos) {
      return InvalidInput("camera.extra_ports: expected type:path (e.g. disk:/tmp/vcam), got \"" + port + "\"");
    }
  }
  return Status::Ok();
}

void ReadCameraOptions(ConfigSection s, CameraOptions* o) {
  ReadOptionFields(s, o);
}

StatusOr<std::vector<CameraInfo>> DetectCameras(const CameraOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  if (options.driver == "fake") return std::vector<CameraInfo>{{FakeCameraOptions().model, FakeCameraOptions().port}};
  return DetectGphotoCameras(options);
}

StatusOr<std::unique_ptr<Camera>> OpenCamera(const CameraOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  if (options.driver == "fake") return std::unique_ptr<Camera>(std::make_unique<FakeCamera>(FakeCameraOptions()));
  return OpenGphotoCamera(options);
}

}  // namespace m23
