#include "drivers/light/port_list.h"

#include <fmt/format.h>
#include <libserialport.h>

#include <memory>

namespace m23 {
namespace {

struct PortListDeleter {
  void operator()(sp_port** list) const { sp_free_port_list(list); }
};

std::string Text(const char* s) {
  return s ? s : "";
}

}  // namespace

StatusOr<std::vector<SerialPortInfo>> ListSerialPorts() {
  sp_port** raw = nullptr;
  if (sp_list_ports(&raw) != SP_OK) {
    char* message = sp_last_error_message();
    const std::string text = Text(message);
    sp_free_error_message(message);
    return IoError("cannot list serial ports: " + text);
  }
  std::unique_ptr<sp_port*, PortListDeleter> list(raw);
  std::vector<SerialPortInfo> ports;
  for (sp_port** p = list.get(); *p; ++p) {
    SerialPortInfo info;
    info.path = Text(sp_get_port_name(*p));
    info.description = Text(sp_get_port_description(*p));
    const sp_transport transport = sp_get_port_transport(*p);
    info.transport = transport == SP_TRANSPORT_USB         ? "usb"
                     : transport == SP_TRANSPORT_BLUETOOTH ? "bluetooth"
                                                           : "native";
    if (transport == SP_TRANSPORT_USB) {
      int vid = -1, pid = -1;
      if (sp_get_port_usb_vid_pid(*p, &vid, &pid) == SP_OK) {
        info.usb_vid = vid;
        info.usb_pid = pid;
      }
      info.serial_number = Text(sp_get_port_usb_serial(*p));
      info.manufacturer = Text(sp_get_port_usb_manufacturer(*p));
    }
    ports.push_back(std::move(info));
  }
  return ports;
}

StatusOr<SerialPortInfo> FindSerialPort(const std::vector<SerialPortInfo>& ports, const PortMatch& match) {
  std::vector<const SerialPortInfo*> found;
  for (const auto& port : ports) {
    if (match.usb_vid >= 0 && port.usb_vid != match.usb_vid) continue;
    if (match.usb_pid >= 0 && port.usb_pid != match.usb_pid) continue;
    if (!match.serial_number.empty() && port.serial_number != match.serial_number) continue;
    found.push_back(&port);
  }
  const std::string wanted =
      fmt::format("USB {:04x}:{:04x}{}", match.usb_vid < 0 ? 0 : match.usb_vid, match.usb_pid < 0 ? 0 : match.usb_pid,
                  match.serial_number.empty() ? "" : " serial " + match.serial_number);
  if (found.empty()) {
    return NotFound("no serial port matches " + wanted + " (" + std::to_string(ports.size()) +
                    " ports present; is the controller plugged in?)");
  }
  if (found.size() > 1) {
    std::string names;
    for (const auto* p : found) names += (names.empty() ? "" : ", ") + p->path;
    return InvalidInput("several ports match " + wanted + " (" + names + "): give the serial number too");
  }
  return *found[0];
}

}  // namespace m23
