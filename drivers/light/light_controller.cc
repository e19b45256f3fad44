#include "drivers/light/light_controller.h"

#include "drivers/light/fake_light_controller.h"
#include "drivers/light/internal/serial_light_controller.h"
#include "drivers/light/port_list.h"

namespace m23 {

Status LightControllerOptions::Check() const {
  if (kind != "serial" && kind != "fake") return InvalidInput("kind: must be serial or fake, got '" + kind + "'");
  if (usb_vid < -1 || usb_vid > 0xffff) return InvalidInput("usb_vid: must be a 16-bit USB vendor id");
  if (usb_pid < -1 || usb_pid > 0xffff) return InvalidInput("usb_pid: must be a 16-bit USB product id");
  if (banner_timeout_ms < 0) return InvalidInput("banner_timeout_ms: must be >= 0");
  if (reply_timeout_ms <= 0) return InvalidInput("reply_timeout_ms: must be > 0");
  if (attempts < 1) return InvalidInput("attempts: must be at least 1");
  if (keepalive_ms < 0) return InvalidInput("keepalive_ms: must be >= 0 (0 disables it)");
  if (fake_channels < 1 || fake_channels > 64) return InvalidInput("fake_channels: must be in [1, 64]");
  return Status::Ok();
}

void LightControllerOptions::ReadConfig(ConfigSection s) {
  s.Read("kind", &kind);
  s.Read("port", &port);
  s.Read("usb_vid", &usb_vid);
  s.Read("usb_pid", &usb_pid);
  s.Read("serial_number", &serial_number);
  s.Read("baud", &baud);
  s.Read("banner_timeout_ms", &banner_timeout_ms);
  s.Read("reply_timeout_ms", &reply_timeout_ms);
  s.Read("attempts", &attempts);
  s.Read("keepalive_ms", &keepalive_ms);
  s.Read("fake_channels", &fake_channels);
}

StatusOr<std::unique_ptr<LightController>> OpenLightController(const LightControllerOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  if (options.kind == "fake") return std::unique_ptr<LightController>(new FakeLightController(options.fake_channels));
  std::string path = options.port;
  if (path.empty()) {
    M23_ASSIGN_OR_RETURN(const auto ports, ListSerialPorts());
    M23_ASSIGN_OR_RETURN(const SerialPortInfo port,
                         FindSerialPort(ports, {options.usb_vid, options.usb_pid, options.serial_number}));
    path = port.path;
  }
  SerialPortOptions serial;
  serial.path = path;
  serial.baud = options.baud;
  M23_ASSIGN_OR_RETURN(auto port, OpenSerialPort(serial));
  return ConnectLightController(std::move(port), options);
}

}  // namespace m23
