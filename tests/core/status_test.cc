#include "core/status.h"

#include <gtest/gtest.h>

namespace m23 {
namespace {

StatusOr<int> Half(int x) {
  if (x % 2) return InvalidInput("x: must be even, got " + std::to_string(x));
  return x / 2;
}

Status Chain(int x, int* out) {
  M23_ASSIGN_OR_RETURN(*out, Half(x));
  return Status::Ok();
}

TEST(Status, CarriesKindMessageAndDeviceCode) {
  const Status s = DeviceError("camera refused", -53);
  EXPECT_FALSE(s.ok());
  EXPECT_EQ(s.code(), StatusCode::kDeviceError);
  EXPECT_EQ(s.device_code(), -53);
  EXPECT_EQ(s.ToString(), "device error: camera refused (device code -53)");
  EXPECT_EQ(s.WithContext("rig").message(), "rig: camera refused");
  EXPECT_TRUE(Status::Ok().WithContext("x").ok());
}

TEST(Status, StatusOrPropagatesThroughMacros) {
  int out = 0;
  EXPECT_TRUE(Chain(8, &out).ok());
  EXPECT_EQ(out, 4);
  const Status failed = Chain(3, &out);
  EXPECT_EQ(failed.code(), StatusCode::kInvalidInput);
  EXPECT_EQ(failed.message(), "x: must be even, got 3");
}

TEST(StatusDeathTest, ValueOfFailedStatusOrIsAProgrammerError) {
  StatusOr<int> failed = Half(3);
  EXPECT_DEATH((void)failed.value(), "value\\(\\) of a failed StatusOr");
}

}  // namespace
}  // namespace m23
