// A byte stream to a device: the SerialPort interface and its POSIX termios implementation.
//
// The I/O goes through termios on the opened device (not libserialport, whose 0.1.1 cannot open
// pseudo-terminals), so the production path is the one the simulator tests exercise.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>

#include "core/status.h"

namespace m23 {

using Clock = std::chrono::steady_clock;

/// A byte stream with deadlines. Implementations: PosixSerialPort; tests may provide others.
class SerialPort {
 public:
  virtual ~SerialPort() = default;
  /// Device path, for messages.
  virtual const std::string& name() const = 0;
  /// Writes all bytes before `deadline`: Timeout, Disconnected or IoError otherwise.
  virtual Status Write(const uint8_t* data, size_t size, Clock::time_point deadline) = 0;
  /// Reads what is available, waiting until `deadline` for at least one byte; returns 0 bytes at
  /// the deadline (not an error). Disconnected when the device went away.
  virtual StatusOr<size_t> Read(uint8_t* buffer, size_t capacity, Clock::time_point deadline) = 0;
  /// Drops everything received and not yet read.
  virtual Status DiscardInput() = 0;
};

struct SerialPortOptions {
  std::string path;       ///< Device, e.g. /dev/ttyUSB0 or a pty (required).
  int baud = 115200;      ///< One of the standard rates 9600 .. 230400.
  bool pulse_dtr = true;  ///< Toggle DTR after opening (resets an Arduino; ignored on a pty).

  Status Check() const;
};

/// Opens `options.path` raw, 8N1, no flow control. Errors say what to do: NotFound for a missing
/// port, PermissionDenied naming the group to join, InvalidInput for a path that is not a tty.
StatusOr<std::unique_ptr<SerialPort>> OpenSerialPort(const SerialPortOptions& options);

/// The Status for a failed open() of a serial device (one place for the advice it gives).
Status SerialOpenError(const std::string& path, int error_number);

}  // namespace m23
