// The LightController of our firmware over a SerialPort (internal to drivers/light).
#pragma once

#include <memory>

#include "drivers/light/internal/serial_port.h"
#include "drivers/light/light_controller.h"

namespace m23 {

/// Completes the handshake on an opened port and returns the controller. Used by
/// OpenLightController, and by tests that open the port themselves.
StatusOr<std::unique_ptr<LightController>> ConnectLightController(std::unique_ptr<SerialPort> port,
                                                                  const LightControllerOptions& options);

}  // namespace m23
