#include "drivers/camera/internal/usb_reset.h"

#include <libusb.h>

#include <cstdio>
#include <memory>

namespace m23 {
namespace {

struct ContextExit {
  void operator()(libusb_context* p) const { libusb_exit(p); }
};
struct HandleClose {
  void operator()(libusb_device_handle* p) const { libusb_close(p); }
};
struct DeviceListFree {
  void operator()(libusb_device** p) const { libusb_free_device_list(p, 1); }
};

std::string UsbError(int code) {
  return std::string(libusb_error_name(code));
}

}  // namespace

Status ParseUsbPort(const std::string& port, int* bus, int* device) {
  int b = 0, d = 0;
  char tail = 0;
  if (std::sscanf(port.c_str(), "usb:%d,%d%c", &b, &d, &tail) != 2) {
    return InvalidInput("port '" + port + "' is not a USB port of the form usb:BBB,DDD");
  }
  *bus = b;
  *device = d;
  return Status::Ok();
}

Status ResetUsbDevice(int bus, int device) {
  libusb_context* raw_context = nullptr;
  if (int r = libusb_init(&raw_context); r != 0) return DeviceError("libusb_init: " + UsbError(r), r);
  std::unique_ptr<libusb_context, ContextExit> context(raw_context);
  libusb_device** raw_list = nullptr;
  const ssize_t n = libusb_get_device_list(context.get(), &raw_list);
  if (n < 0) return DeviceError("libusb_get_device_list: " + UsbError(static_cast<int>(n)), static_cast<int>(n));
  std::unique_ptr<libusb_device*, DeviceListFree> list(raw_list);
  const std::string where = "USB device " + std::to_string(bus) + ":" + std::to_string(device);
  for (ssize_t i = 0; i < n; ++i) {
    libusb_device* dev = raw_list[i];
    if (libusb_get_bus_number(dev) != bus || libusb_get_device_address(dev) != device) continue;
    libusb_device_handle* raw_handle = nullptr;
    if (int r = libusb_open(dev, &raw_handle); r != 0) {
      if (r == LIBUSB_ERROR_ACCESS) return PermissionDenied("open " + where + ": permission denied (udev rules?)");
      return DeviceError("open " + where + ": " + UsbError(r), r);
    }
    std::unique_ptr<libusb_device_handle, HandleClose> handle(raw_handle);
    const int r = libusb_reset_device(handle.get());
    // NOT_FOUND after a reset means the device re-enumerated, which is what we want.
    if (r != 0 && r != LIBUSB_ERROR_NOT_FOUND) return DeviceError("reset " + where + ": " + UsbError(r), r);
    return Status::Ok();
  }
  return NotFound(where + " is not on the bus");
}

}  // namespace m23
