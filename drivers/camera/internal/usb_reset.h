// Resetting a hung USB camera through libusb. Private to drivers/camera.
#pragma once

#include <string>

#include "core/status.h"

namespace m23 {

/// Parses a gphoto2 USB port path "usb:BBB,DDD" into bus and device numbers. InvalidInput for
/// any other port (e.g. "disk:/tmp/vcam" or the generic "usb:").
Status ParseUsbPort(const std::string& port, int* bus, int* device);

/// Resets the USB device at `bus`/`device` (libusb_reset_device). The device usually comes back
/// under a new device number, so the caller must detect the camera again afterwards.
Status ResetUsbDevice(int bus, int device);

}  // namespace m23
