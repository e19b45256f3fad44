#include "core/status.h"

#include <cstdio>
#include <cstdlib>
#include <iostream>

namespace m23 {

const char* StatusCodeName(StatusCode code) {
  switch (code) {
    case StatusCode::kOk: return "ok";
    case StatusCode::kInvalidInput: return "invalid input";
    case StatusCode::kNotFound: return "not found";
    case StatusCode::kIoError: return "i/o error";
    case StatusCode::kTimeout: return "timeout";
    case StatusCode::kBusy: return "busy";
    case StatusCode::kDisconnected: return "disconnected";
    case StatusCode::kDeviceError: return "device error";
    case StatusCode::kPermission: return "permission denied";
    case StatusCode::kCancelled: return "cancelled";
    case StatusCode::kFailed: return "failed";
  }
  return "unknown";
}

std::string Status::ToString() const {
  if (ok()) return "ok";
  std::string text = std::string(StatusCodeName(code_)) + ": " + message_;
  if (code_ == StatusCode::kDeviceError) text += " (device code " + std::to_string(device_code_) + ")";
  return text;
}

Status Status::WithContext(const std::string& context) const {
  if (ok()) return *this;
  return Status(code_, context + ": " + message_, device_code_);
}

Status Status::InTable(const std::string& table) const {
  if (ok()) return *this;
  return Status(code_, table + "." + message_, device_code_);
}

namespace internal {

CheckFailure::CheckFailure(const char* file, int line, const char* condition) {
  stream_ << "CHECK failed at " << file << ":" << line << ": " << condition << " ";
}

CheckFailure::~CheckFailure() {
  std::cerr << stream_.str() << std::endl;
  std::abort();
}

}  // namespace internal
}  // namespace m23
