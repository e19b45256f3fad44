// The serial driver's answers to what can be wrong with a port, each with its message.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <pty.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <thread>

#include "drivers/light/internal/serial_light_controller.h"
#include "drivers/light/port_list.h"
#include "firmware/protocol/protocol.h"

namespace m23 {
namespace {

// A pseudo-terminal whose master side a test thread plays the device on.
class FakeDevice {
 public:
  FakeDevice() {
    char name[256];
    EXPECT_EQ(::openpty(&master_, &slave_, name, nullptr, nullptr), 0);
    path_ = name;
  }
  ~FakeDevice() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
    ::close(master_);
    ::close(slave_);
  }
  const std::string& path() const { return path_; }
  // Runs `reply(packet)` for every request frame the host sends; what it returns is sent back.
  void Serve(std::function<std::vector<uint8_t>(const uint8_t*, size_t)> reply) {
    thread_ = std::thread([this, reply] {
      proto_deframer_t d;
      proto_deframer_init(&d);
      ::fcntl(master_, F_SETFL, O_NONBLOCK);
      while (!stop_) {
        uint8_t b;
        if (::read(master_, &b, 1) != 1) {
          std::this_thread::sleep_for(std::chrono::milliseconds(1));
          continue;
        }
        uint8_t packet[PROTO_MAX_PACKET], len = 0;
        if (proto_deframer_push(&d, b, packet, &len) != PROTO_DEFRAME_PACKET) continue;
        const std::vector<uint8_t> out = reply(packet, len);
        if (!out.empty()) {
          EXPECT_EQ(::write(master_, out.data(), out.size()), static_cast<ssize_t>(out.size()));
        }
      }
    });
  }
  // Streams `text` over and over, as a device of another kind would.
  void Chatter(const std::string& text) {
    thread_ = std::thread([this, text] {
      while (!stop_) {
        (void)!::write(master_, text.data(), text.size());
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
    });
  }

 private:
  int master_ = -1, slave_ = -1;
  std::string path_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

LightControllerOptions FastOptions(const std::string& port) {
  LightControllerOptions o;
  o.port = port;
  o.banner_timeout_ms = 0;
  o.reply_timeout_ms = 100;
  o.attempts = 2;
  return o;
}

TEST(SerialErrors, NoSuchPort) {
  const auto c = OpenLightController(FastOptions("/dev/ttyNOPE42"));
  EXPECT_EQ(c.status().code(), StatusCode::kNotFound);
  EXPECT_NE(c.status().message().find("/dev/ttyNOPE42: no such serial port"), std::string::npos);
}

TEST(SerialErrors, NotATty) {
  const auto c = OpenLightController(FastOptions("/dev/null"));
  EXPECT_EQ(c.status().code(), StatusCode::kInvalidInput);
  EXPECT_EQ(c.status().message(), "/dev/null: not a serial device (not a tty)");
}

TEST(SerialErrors, PermissionAdviceNamesTheGroup) {
  // Tests run as root, so the open itself cannot be refused; the advice is one function.
  const Status s = SerialOpenError("/dev/ttyUSB0", EACCES);
  EXPECT_EQ(s.code(), StatusCode::kPermission);
  EXPECT_NE(s.message().find("sudo usermod -aG"), std::string::npos) << s.message();
  EXPECT_EQ(SerialOpenError("/dev/ttyUSB0", EBUSY).code(), StatusCode::kBusy);
}

TEST(SerialErrors, SilentPortIsNotOurController) {
  FakeDevice device;
  const auto c = OpenLightController(FastOptions(device.path()));
  EXPECT_EQ(c.status().code(), StatusCode::kFailed);
  EXPECT_NE(c.status().message().find("no merge23d light controller answered"), std::string::npos)
      << c.status().message();
}

TEST(SerialErrors, WrongDeviceOnThePort) {
  FakeDevice device;
  device.Chatter("$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47\r\n");
  const auto c = OpenLightController(FastOptions(device.path()));
  EXPECT_EQ(c.status().code(), StatusCode::kFailed);
  EXPECT_NE(c.status().message().find("wrong device on the port"), std::string::npos) << c.status().message();
}

TEST(SerialErrors, FirmwareTooOld) {
  FakeDevice device;
  device.Serve([](const uint8_t* packet, size_t len) {
    proto_request_t request{};
    std::vector<uint8_t> frame(PROTO_MAX_FRAME);
    if (proto_parse_request(packet, len, &request) != PROTO_OK) return std::vector<uint8_t>();
    proto_hello_t hello{};
    hello.protocol_version = 0;  // older than ours
    hello.fw_major = 0;
    hello.fw_minor = 9;
    hello.channel_count = 16;
    uint8_t payload[PROTO_HELLO_SIZE], reply[PROTO_MAX_PACKET];
    const size_t n = proto_build_ack(reply, request.seq, request.command, payload, proto_encode_hello(&hello, payload));
    frame.resize(proto_frame_encode(reply, n, frame.data(), frame.size()));
    return frame;
  });
  const auto c = OpenLightController(FastOptions(device.path()));
  EXPECT_EQ(c.status().code(), StatusCode::kFailed);
  EXPECT_NE(c.status().message().find("firmware 0.9.0 speaks protocol 0 but this merge23d needs protocol 1: update"),
            std::string::npos)
      << c.status().message();
}

TEST(PortList, FindsTheOneMatchingPort) {
  const std::vector<SerialPortInfo> ports = {{"/dev/ttyUSB0", "GPS", "usb", 0x1546, 0x01a7, "A1", ""},
                                             {"/dev/ttyUSB1", "Nano", "usb", 0x1a86, 0x7523, "X9", ""},
                                             {"/dev/ttyUSB2", "Nano", "usb", 0x1a86, 0x7523, "X7", ""},
                                             {"/dev/ttyS0", "", "native", -1, -1, "", ""}};
  auto found = FindSerialPort(ports, {0x1a86, 0x7523, "X7"});
  ASSERT_TRUE(found.ok());
  EXPECT_EQ(found->path, "/dev/ttyUSB2");
  EXPECT_EQ(FindSerialPort(ports, {0x1a86, 0x7523, ""}).status().code(), StatusCode::kInvalidInput);
  EXPECT_NE(FindSerialPort(ports, {0x2341, 0x0043, ""}).status().message().find("no serial port matches USB 2341:0043"),
            std::string::npos);
  EXPECT_TRUE(ListSerialPorts().ok());  // whatever this machine has, listing works
}

}  // namespace
}  // namespace m23
