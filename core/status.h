// Status and StatusOr: how merge23d reports what went wrong.
//
// STYLE.md names three kinds of failure, and each has its place:
//  - a programmer's bug: M23_CHECK (core/check.h), which aborts;
//  - bad input or configuration: StatusCode::kInvalidInput (or kNotFound, kIoError for files),
//    with a message naming the file, the field or line, and what was expected;
//  - a device's failure: kTimeout, kBusy, kDisconnected, kDeviceError (with the device's own
//    code), which the caller must handle (retry, reconnect, give up).
#pragma once

#include <optional>
#include <string>
#include <utility>
#include <variant>

#include "core/check.h"

namespace m23 {

/// What kind of failure a Status reports.
enum class StatusCode {
  kOk = 0,
  kInvalidInput,  ///< Malformed file, wrong config value, bad argument from a user.
  kNotFound,      ///< A file, device or entry that should exist does not.
  kIoError,       ///< Reading or writing a file or stream failed.
  kTimeout,       ///< A device or operation did not answer before its deadline.
  kBusy,          ///< A device is busy; retrying later may succeed.
  kDisconnected,  ///< A device went away; reopening may succeed.
  kDeviceError,   ///< A device reported an error of its own (see Status::device_code()).
  kPermission,    ///< The operating system refused access (file or device permissions).
  kCancelled,     ///< The user or a signal stopped the operation.
  kFailed,        ///< An algorithm ran but produced no usable result (e.g. did not converge).
};

/// Short lower-case name of a code, e.g. "invalid input".
const char* StatusCodeName(StatusCode code);

/// Outcome of an operation: kOk, or a code with a message meant for the user.
class [[nodiscard]] Status {
 public:
  Status() = default;
  Status(StatusCode code, std::string message, int device_code = 0)
      : code_(code), message_(std::move(message)), device_code_(device_code) {}

  static Status Ok() { return {}; }

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }
  /// The device's or C library's own error code, when code() is kDeviceError (else 0).
  int device_code() const { return device_code_; }

  /// "invalid input: mesh.ply: face 3 refers to vertex 12 of 10".
  std::string ToString() const;

  /// The same status with "context: " in front of its message (no-op when ok).
  Status WithContext(const std::string& context) const;
  /// The same status with "table." in front of its message: a field's "views: expected >= 1"
  /// becomes "capture.views: expected >= 1", the way a TOML file names it (no-op when ok).
  Status InTable(const std::string& table) const;

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
  int device_code_ = 0;
};

/// Builders, one per kind, so call sites read as what happened.
inline Status InvalidInput(std::string message) {
  return {StatusCode::kInvalidInput, std::move(message)};
}
inline Status NotFound(std::string message) {
  return {StatusCode::kNotFound, std::move(message)};
}
inline Status IoError(std::string message) {
  return {StatusCode::kIoError, std::move(message)};
}
inline Status Timeout(std::string message) {
  return {StatusCode::kTimeout, std::move(message)};
}
inline Status Busy(std::string message) {
  return {StatusCode::kBusy, std::move(message)};
}
inline Status Disconnected(std::string message) {
  return {StatusCode::kDisconnected, std::move(message)};
}
inline Status DeviceError(std::string message, int device_code) {
  return {StatusCode::kDeviceError, std::move(message), device_code};
}
inline Status PermissionDenied(std::string message) {
  return {StatusCode::kPermission, std::move(message)};
}
inline Status Cancelled(std::string message) {
  return {StatusCode::kCancelled, std::move(message)};
}
inline Status Failed(std::string message) {
  return {StatusCode::kFailed, std::move(message)};
}

/// A value or the Status saying why there is none.
template <typename T>
class [[nodiscard]] StatusOr {
 public:
  StatusOr(T value) : value_(std::move(value)) {}         // NOLINT: implicit by design
  StatusOr(Status status) : status_(std::move(status)) {  // NOLINT: implicit by design
    M23_CHECK(!status_.ok()) << "StatusOr built from an ok Status without a value";
  }

  bool ok() const { return value_.has_value(); }
  const Status& status() const { return status_; }

  const T& value() const& {
    M23_CHECK(ok()) << "value() of a failed StatusOr: " << status_.ToString();
    return *value_;
  }
  T& value() & {
    M23_CHECK(ok()) << "value() of a failed StatusOr: " << status_.ToString();
    return *value_;
  }
  T&& value() && {
    M23_CHECK(ok()) << "value() of a failed StatusOr: " << status_.ToString();
    return std::move(*value_);
  }
  const T& operator*() const& { return value(); }
  T& operator*() & { return value(); }
  const T* operator->() const { return &value(); }
  T* operator->() { return &value(); }

 private:
  std::optional<T> value_;
  Status status_;
};

}  // namespace m23

/// Returns from the enclosing function when `expr` (a Status) is not ok.
#define M23_RETURN_IF_ERROR(expr)              \
  do {                                         \
    ::m23::Status m23_status_ = (expr);        \
    if (!m23_status_.ok()) return m23_status_; \
  } while (0)

#define M23_CONCAT_INNER_(a, b) a##b
#define M23_CONCAT_(a, b) M23_CONCAT_INNER_(a, b)
/// `M23_ASSIGN_OR_RETURN(auto mesh, ReadMesh(path));` assigns the value or returns the Status.
#define M23_ASSIGN_OR_RETURN(lhs, expr) M23_ASSIGN_OR_RETURN_IMPL_(M23_CONCAT_(m23_sor_, __LINE__), lhs, expr)
#define M23_ASSIGN_OR_RETURN_IMPL_(tmp, lhs, expr) \
  auto tmp = (expr);                               \
  if (!tmp.ok()) return tmp.status();              \
  lhs = std::move(tmp).value()
