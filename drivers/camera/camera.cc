#include "drivers/camera/camera.h"

#include <map>

#include "drivers/camera/fake_camera.h"
#include "drivers/camera/internal/gphoto2_camera.h"

namespace m23 {

const std::vector<std::string>& LogicalSettingNames() {
  static const std::vector<std::string> kNames = {"iso", "shutter", "aperture", "image_format", "capture_target"};
  return kNames;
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
  if (driver != "gphoto2" && driver != "fake") {
    return InvalidInput("camera.driver: expected \"gphoto2\" or \"fake\", got \"" + driver + "\"");
  }
  const std::pair<const char*, int> positive[] = {
      {"call_timeout_ms", call_timeout_ms},         {"capture_timeout_ms", capture_timeout_ms},
      {"download_timeout_ms", download_timeout_ms}, {"event_timeout_ms", event_timeout_ms},
      {"busy_backoff_ms", busy_backoff_ms},         {"busy_backoff_max_ms", busy_backoff_max_ms}};
  for (const auto& [name, value] : positive) {
    if (value <= 0) return InvalidInput(std::string("camera.") + name + ": must be > 0, got " + std::to_string(value));
  }
  if (busy_backoff_max_ms < busy_backoff_ms) {
    return InvalidInput("camera.busy_backoff_max_ms: must be >= busy_backoff_ms (" + std::to_string(busy_backoff_ms) +
                        "), got " + std::to_string(busy_backoff_max_ms));
  }
  if (busy_retries < 0) return InvalidInput("camera.busy_retries: must be >= 0, got " + std::to_string(busy_retries));
  if (reinit_attempts < 0) {
    return InvalidInput("camera.reinit_attempts: must be >= 0, got " + std::to_string(reinit_attempts));
  }
  for (const std::string& port : extra_ports) {
    if (port.find(':') == std::string::npos) {
      return InvalidInput("camera.extra_ports: expected type:path (e.g. disk:/tmp/vcam), got \"" + port + "\"");
    }
  }
  return Status::Ok();
}

void ReadCameraOptions(ConfigSection s, CameraOptions* o) {
  s.Read("driver", &o->driver);
  s.Read("model", &o->model);
  s.Read("port", &o->port);
  s.Read("camlibs_dir", &o->camlibs_dir);
  s.Read("extra_ports", &o->extra_ports);
  s.Read("call_timeout_ms", &o->call_timeout_ms);
  s.Read("capture_timeout_ms", &o->capture_timeout_ms);
  s.Read("download_timeout_ms", &o->download_timeout_ms);
  s.Read("event_timeout_ms", &o->event_timeout_ms);
  s.Read("busy_retries", &o->busy_retries);
  s.Read("busy_backoff_ms", &o->busy_backoff_ms);
  s.Read("busy_backoff_max_ms", &o->busy_backoff_max_ms);
  s.Read("reinit_attempts", &o->reinit_attempts);
  s.Read("usb_reset", &o->usb_reset);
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
