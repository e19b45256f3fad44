#include "core/base64.h"

#include <gtest/gtest.h>

namespace m23 {
namespace {

TEST(Base64, Rfc4648TestVectors) {
  // RFC 4648, section 10.
  EXPECT_EQ(Base64(""), "");
  EXPECT_EQ(Base64("f"), "Zg==");
  EXPECT_EQ(Base64("fo"), "Zm8=");
  EXPECT_EQ(Base64("foo"), "Zm9v");
  EXPECT_EQ(Base64("foob"), "Zm9vYg==");
  EXPECT_EQ(Base64("fooba"), "Zm9vYmE=");
  EXPECT_EQ(Base64("foobar"), "Zm9vYmFy");
  // Every byte value, high bits included: the last two of the alphabet and no sign extension.
  EXPECT_EQ(Base64(std::string("\xfb\xff\xbf", 3)), "+/+/");
  EXPECT_EQ(Base64(std::string("\0\0\0", 3)), "AAAA");
}

TEST(Base64, DecodesWhatItEncodesAndRefusesWhatIsNot) {
  std::string all;
  for (int b = 0; b < 256; ++b) all += static_cast<char>(b);
  for (size_t n : {0, 1, 2, 3, 100, 255, 256}) {
    const StatusOr<std::string> back = FromBase64(Base64(all.substr(0, n)));
    ASSERT_TRUE(back.ok()) << back.status().ToString();
    EXPECT_EQ(*back, all.substr(0, n)) << n;
  }
  EXPECT_EQ(*FromBase64("Zm9vYmE="), "fooba");
  EXPECT_EQ(FromBase64("Zm9").status().code(), StatusCode::kInvalidInput);   // not a multiple of 4
  EXPECT_EQ(FromBase64("Zm*v").status().code(), StatusCode::kInvalidInput);  // not the alphabet
  EXPECT_EQ(FromBase64("Z=9v").status().code(), StatusCode::kInvalidInput);  // padding inside
  EXPECT_EQ(FromBase64("Zg==Zm9v").status().code(), StatusCode::kInvalidInput);
  EXPECT_NE(FromBase64("Zm*v").status().message().find("character 2"), std::string::npos);
}

}  // namespace
}  // namespace m23
