#include "core/image_io.h"

#include <gtest/gtest.h>

#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <random>

#include "core/json.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {
namespace fs = std::filesystem;

NormalMap RandomMap(int w, int h) {
  NormalMap map;
  map.normals = cv::Mat(h, w, CV_32FC3);
  map.mask = cv::Mat(h, w, CV_8U, cv::Scalar(255));
  std::mt19937 rng(2);
  std::normal_distribution<float> g;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      cv::Vec3f n(g(rng), g(rng), -std::abs(g(rng)) - 0.1f);
      map.normals.at<cv::Vec3f>(y, x) = n / cv::norm(n);
      if ((x + y) % 7 == 0) map.mask.at<uint8_t>(y, x) = 0;
    }
  }
  return map;
}

TEST(ImageIo, NormalMapRoundTripIsExactAndKeepsXInRed) {
  const fs::path dir = testing::MakeTempDir("image");
  const NormalMap map = RandomMap(37, 23);
  ASSERT_TRUE(WriteNormalMap(dir / "normals.exr", map).ok());
  EXPECT_TRUE(fs::exists(dir / "normals.json"));
  EXPECT_TRUE(fs::exists(dir / "normals_preview.png"));
  const auto back = ReadNormalMap(dir / "normals.exr");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(cv::countNonZero(back->mask != map.mask), 0);
  for (int y = 0; y < 23; ++y) {
    for (int x = 0; x < 37; ++x) {
      if (!map.mask.at<uint8_t>(y, x)) continue;
      ASSERT_EQ(back->normals.at<cv::Vec3f>(y, x), map.normals.at<cv::Vec3f>(y, x));
    }
  }
  // Another tool reading the EXR sees x in the red channel (OpenCV gives BGR: red is last).
  ::setenv("OPENCV_IO_ENABLE_OPENEXR", "1", 0);
  const cv::Mat raw = cv::imread((dir / "normals.exr").string(), cv::IMREAD_UNCHANGED);
  EXPECT_EQ(raw.at<cv::Vec3f>(1, 1)[2], map.normals.at<cv::Vec3f>(1, 1)[0]);
  // The 16-bit preview maps [-1, 1] to [0, 65535].
  const cv::Mat preview = cv::imread((dir / "normals_preview.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(preview.type(), CV_16UC3);
  EXPECT_NEAR(preview.at<cv::Vec3w>(1, 1)[2], (map.normals.at<cv::Vec3f>(1, 1)[0] + 1) * 32767.5, 1.0);
}

TEST(ImageIo, ForeignFrameInSidecarIsRejected) {
  const fs::path dir = testing::MakeTempDir("image");
  ASSERT_TRUE(WriteNormalMap(dir / "n.exr", RandomMap(8, 8)).ok());
  ASSERT_TRUE(WriteJsonFile(dir / "n.json", Json{{"frame", "opengl: y up"}}).ok());
  const auto map = ReadNormalMap(dir / "n.exr");
  EXPECT_EQ(map.status().code(), StatusCode::kInvalidInput);
  EXPECT_NE(map.status().message().find("frame is 'opengl: y up'"), std::string::npos);
}

TEST(ImageIo, MaskOfWrongSizeAndUnreadableFiles) {
  const fs::path dir = testing::MakeTempDir("image");
  ASSERT_TRUE(WriteNormalMap(dir / "n.exr", RandomMap(8, 8)).ok());
  ASSERT_TRUE(WriteMask(dir / "m.png", cv::Mat(4, 8, CV_8U, cv::Scalar(255))).ok());
  EXPECT_NE(
      ReadNormalMap(dir / "n.exr", dir / "m.png").status().message().find("mask is 8x4 but the normal map is 8x8"),
      std::string::npos);
  std::ofstream(dir / "junk.exr") << "not an image";
  EXPECT_EQ(ReadNormalMap(dir / "junk.exr").status().code(), StatusCode::kInvalidInput);
  EXPECT_EQ(ReadMask(dir / "absent.png").status().code(), StatusCode::kNotFound);
}

uint32_t Crc32(const std::string& bytes) {  // PNG's CRC (ISO 3309), bit by bit
  uint32_t crc = 0xffffffffu;
  for (unsigned char b : bytes) {
    crc ^= b;
    for (int k = 0; k < 8; ++k) crc = (crc >> 1) ^ (0xedb88320u & (0u - (crc & 1u)));
  }
  return crc ^ 0xffffffffu;
}

// A PNG whose header claims 100000 x 100000 pixels (and holds almost nothing).
void WriteHugeHeaderPng(const fs::path& path) {
  auto be32 = [](uint32_t v) { return std::string{char(v >> 24), char(v >> 16), char(v >> 8), char(v)}; };
  auto chunk = [&](const std::string& type, const std::string& data) {
    const std::string body = type + data;
    return be32(static_cast<uint32_t>(data.size())) + body + be32(Crc32(body));
  };
  const std::string ihdr = be32(100000) + be32(100000) + std::string{8, 0, 0, 0, 0};
  std::ofstream(path, std::ios::binary) << std::string("\x89PNG\r\n\x1a\n", 8) << chunk("IHDR", ihdr)
                                        << chunk("IDAT", std::string("\x78\x9c\x03\x00\x00\x00\x00\x01", 8))
                                        << chunk("IEND", "");
}

TEST(ImageIo, AHeaderClaimingTooManyPixelsIsBadInputNamingTheFile) {
  const fs::path dir = testing::MakeTempDir("image");
  WriteHugeHeaderPng(dir / "huge.png");
  for (const auto& status : {ReadMask(dir / "huge.png").status(), ReadImageFile(dir / "huge.png", -1).status()}) {
    EXPECT_EQ(status.code(), StatusCode::kInvalidInput);
    EXPECT_NE(status.message().find((dir / "huge.png").string() + ": the image header claims more than 2^30 pixels"),
              std::string::npos)
        << status.message();
  }
}

TEST(Json, TextThatIsNotUtf8IsWrittenWithReplacementCharacters) {
  const std::string name = std::string("session-") + char(0xff) + "-x";
  const std::string text = DumpJson(Json{{"path", name}});
  EXPECT_EQ(text, "{\"path\":\"session-\xef\xbf\xbd-x\"}");
  const fs::path dir = testing::MakeTempDir("json");
  ASSERT_TRUE(WriteJsonFile(dir / "a.json", Json{{"path", name}}).ok());
  EXPECT_TRUE(ReadJsonFile(dir / "a.json").ok());
  // A number beyond a double is nlohmann's out_of_range, not a parse_error (found by tests/fuzz).
  std::ofstream(dir / "big.json") << "{\"a\": 1e999}";
  const auto big = ReadJsonFile(dir / "big.json");
  EXPECT_EQ(big.status().code(), StatusCode::kInvalidInput);
  EXPECT_NE(big.status().message().find("big.json: not valid JSON"), std::string::npos) << big.status().message();
}

}  // namespace
}  // namespace m23
