// M23_CHECK: assertions for programmer errors only (never for bad input or device failures).
#pragma once

#include <sstream>

namespace m23::internal {

/// Collects a message, prints it with the failed condition and aborts when destroyed.
class CheckFailure {
 public:
  CheckFailure(const char* file, int line, const char* condition);
  [[noreturn]] ~CheckFailure();
  template <typename T>
  CheckFailure& operator<<(const T& value) {
    stream_ << value;
    return *this;
  }

 private:
  std::ostringstream stream_;
};

/// Lets `M23_CHECK(c) << ...` be an expression of type void.
struct Voidify {
  void operator&(const CheckFailure&) {}
};

}  // namespace m23::internal

#define M23_CHECK(condition) \
  (condition) ? (void)0 : ::m23::internal::Voidify() & ::m23::internal::CheckFailure(__FILE__, __LINE__, #condition)
