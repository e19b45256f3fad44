// Serial ports of this machine, with their USB identity (libserialport).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "core/status.h"

namespace m23 {

struct SerialPortInfo {
  std::string path;         ///< e.g. /dev/ttyUSB0
  std::string description;  ///< e.g. "USB2.0-Serial"
  std::string transport;    ///< "usb", "native", "bluetooth"
  int usb_vid = -1;         ///< USB vendor id, -1 when not USB
  int usb_pid = -1;         ///< USB product id, -1 when not USB
  std::string serial_number;
  std::string manufacturer;
};

/// Every serial port libserialport sees.
StatusOr<std::vector<SerialPortInfo>> ListSerialPorts();

/// What identifies a controller among the ports: VID/PID (-1 = any) and optional serial number.
struct PortMatch {
  int usb_vid = -1;
  int usb_pid = -1;
  std::string serial_number;
};

/// The one port matching `match`: NotFound when none, InvalidInput when several (listing them).
StatusOr<SerialPortInfo> FindSerialPort(const std::vector<SerialPortInfo>& ports, const PortMatch& match);

}  // namespace m23
