#include "drivers/light/internal/serial_port.h"

#include <fcntl.h>
#include <grp.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/stat.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <thread>

#include "core/logging.h"

namespace m23 {
namespace {

// RAII for a file descriptor.
class Fd {
 public:
  explicit Fd(int fd = -1) : fd_(fd) {}
  ~Fd() {
    if (fd_ >= 0) ::close(fd_);
  }
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  int get() const { return fd_; }

 private:
  int fd_;
};

speed_t BaudConstant(int baud) {
  switch (baud) {
    case 9600: return B9600;
    case 19200: return B19200;
    case 38400: return B38400;
    case 57600: return B57600;
    case 115200: return B115200;
    case 230400: return B230400;
    default: return 0;
  }
}

int MillisecondsUntil(Clock::time_point deadline) {
  const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
  return left <= 0 ? 0 : static_cast<int>(std::min<int64_t>(left, 60000));
}

class PosixSerialPort final : public SerialPort {
 public:
  PosixSerialPort(std::string path, int fd) : path_(std::move(path)), fd_(fd) {}

  const std::string& name() const override { return path_; }

  Status Write(const uint8_t* data, size_t size, Clock::time_point deadline) override {
    size_t done = 0;
    while (done < size) {
      pollfd p{fd_.get(), POLLOUT, 0};
      const int ready = ::poll(&p, 1, MillisecondsUntil(deadline));
      if (ready < 0 && errno == EINTR) continue;
      if (ready < 0) return IoError(path_ + ": poll failed: " + std::strerror(errno));
      if (p.revents & (POLLHUP | POLLERR | POLLNVAL)) return Disconnected(path_ + ": the device went away");
      if (ready == 0) return Timeout(path_ + ": write did not complete before its deadline");
      const ssize_t n = ::write(fd_.get(), data + done, size - done);
      if (n < 0 && (errno == EAGAIN || errno == EINTR)) continue;
      if (n < 0 && (errno == EIO || errno == ENXIO || errno == ENODEV)) {
        return Disconnected(path_ + ": the device went away (" + std::strerror(errno) + ")");
      }
      if (n < 0) return IoError(path_ + ": write failed: " + std::strerror(errno));
      done += static_cast<size_t>(n);
    }
    return Status::Ok();
  }

  StatusOr<size_t> Read(uint8_t* buffer, size_t capacity, Clock::time_point deadline) override {
    while (true) {
      pollfd p{fd_.get(), POLLIN, 0};
      const int ready = ::poll(&p, 1, MillisecondsUntil(deadline));
      if (ready < 0 && errno == EINTR) continue;
      if (ready < 0) return IoError(path_ + ": poll failed: " + std::strerror(errno));
      if (ready == 0) return size_t{0};
      if ((p.revents & POLLIN) == 0 && (p.revents & (POLLHUP | POLLERR | POLLNVAL))) {
        return Disconnected(path_ + ": the device went away");
      }
      const ssize_t n = ::read(fd_.get(), buffer, capacity);
      if (n < 0 && (errno == EAGAIN || errno == EINTR)) continue;
      if (n < 0 && (errno == EIO || errno == ENXIO || errno == ENODEV)) {
        return Disconnected(path_ + ": the device went away (" + std::strerror(errno) + ")");
      }
      if (n < 0) return IoError(path_ + ": read failed: " + std::strerror(errno));
      if (n == 0) return Disconnected(path_ + ": end of stream");
      return static_cast<size_t>(n);
    }
  }

  Status DiscardInput() override {
    if (::tcflush(fd_.get(), TCIFLUSH) != 0 && errno != ENOTTY) {
      return IoError(path_ + ": cannot flush input: " + std::strerror(errno));
    }
    // A pty's other side may still be writing what was queued: drain what is there now.
    uint8_t scratch[256];
    while (true) {
      auto n = Read(scratch, sizeof scratch, Clock::now());
      if (!n.ok()) return n.status();
      if (*n == 0) return Status::Ok();
    }
  }

 private:
  std::string path_;
  Fd fd_;
};

}  // namespace

Status SerialPortOptions::Check() const {
  if (path.empty()) return InvalidInput("port: a serial device path is required (see `merge23d rig ports`)");
  if (BaudConstant(baud) == 0) {
    return InvalidInput("baud: " + std::to_string(baud) + " is not one of 9600, 19200, 38400, 57600, 115200, 230400");
  }
  return Status::Ok();
}

Status SerialOpenError(const std::string& path, int error_number) {
  switch (error_number) {
    case ENOENT:
      return NotFound(path + ": no such serial port (is the controller plugged in? `merge23d rig ports` lists them)");
    case EACCES:
    case EPERM: {
      std::string group_name = "dialout";
      struct stat st {};
      if (::stat(path.c_str(), &st) == 0) {
        if (const struct group* g = ::getgrgid(st.st_gid)) group_name = g->gr_name;
      }
      return PermissionDenied(path + ": permission denied; add yourself to the '" + group_name +
                              "' group (sudo usermod -aG " + group_name + " $USER) and log in again");
    }
    case EBUSY: return Busy(path + ": the port is in use by another program (check with `fuser " + path + "`)");
    case ENXIO:
    case ENODEV: return Disconnected(path + ": the device is not connected");
    default: return IoError(path + ": cannot open: " + std::strerror(error_number));
  }
}

StatusOr<std::unique_ptr<SerialPort>> OpenSerialPort(const SerialPortOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  const int raw_fd = ::open(options.path.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (raw_fd < 0) return SerialOpenError(options.path, errno);
  auto port = std::make_unique<PosixSerialPort>(options.path, raw_fd);
  if (!::isatty(raw_fd)) return InvalidInput(options.path + ": not a serial device (not a tty)");
  termios tio{};
  if (::tcgetattr(raw_fd, &tio) != 0) return IoError(options.path + ": tcgetattr failed: " + std::strerror(errno));
  ::cfmakeraw(&tio);
  tio.c_cflag |= CLOCAL | CREAD;
  tio.c_cflag &= ~(CSTOPB | CRTSCTS | PARENB);
  tio.c_cc[VMIN] = 0;
  tio.c_cc[VTIME] = 0;
  ::cfsetispeed(&tio, BaudConstant(options.baud));
  ::cfsetospeed(&tio, BaudConstant(options.baud));
  if (::tcsetattr(raw_fd, TCSANOW, &tio) != 0) {
    return IoError(options.path + ": cannot configure the line: " + std::strerror(errno));
  }
  if (options.pulse_dtr) {
    // An Arduino resets on the falling edge of DTR; a pty has no modem lines (ENOTTY/EINVAL).
    int dtr = TIOCM_DTR;
    if (::ioctl(raw_fd, TIOCMBIC, &dtr) == 0) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      ::ioctl(raw_fd, TIOCMBIS, &dtr);
    }
  }
  GetLogger("drivers")->debug("opened {} at {} baud", options.path, options.baud);
  return std::unique_ptr<SerialPort>(std::move(port));
}

}  // namespace m23
