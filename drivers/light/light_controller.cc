#include "drivers/light/light_controller.h"

#include "drivers/light/fake_light_controller.h"
#include "drivers/light/internal/serial_light_controller.h"
#include "drivers/light/port_list.h"

namespace m23 {

Status LightControllerOptions::Check() const {
  return CheckOptionFields(*this);
}

void LightControllerOptions::ReadConfig(ConfigSection s) {
  ReadOptionFields(s, this);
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
