// The decoders on files the tests write themselves: DNGs through libtiff (so LibRaw's real DNG
// path runs), 8- and 16-bit PNG, JPEG with an EXIF block made by libexif, and TGA.
#include "image/decode.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "capture/virtual/internal/dng_writer.h"
#include "core/file_util.h"
#include "tests/testing/exif_jpeg.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {
namespace fs = std::filesystem;

constexpr double kBlack = 512;
constexpr uint32_t kWhite = 15000;

// LinearRaw DNG: R ramps across x from the black level past saturation; G and B fixed fractions.
DngSpec RampSpec() {
  DngSpec spec;
  spec.width = 80;
  spec.height = 32;  // LibRaw (like dcraw) refuses images under 22 pixels a side
  spec.samples = 3;
  spec.black_level = kBlack;
  spec.white_level = kWhite;
  for (int y = 0; y < spec.height; ++y) {
    for (int x = 0; x < spec.width; ++x) {
      const double r = kBlack + 200.0 * x;  // saturates at x >= 73
      spec.pixels.push_back(static_cast<uint16_t>(std::min(r, 16383.0)));
      spec.pixels.push_back(static_cast<uint16_t>(kBlack + 100.0 * x));  // G, up to 8412
      spec.pixels.push_back(static_cast<uint16_t>(kBlack + 3000));       // B flat
    }
  }
  return spec;
}

// What the decoding conventions (image_decode.h) say a raw value becomes.
double Expected(double raw, double wb_ratio = 1.0) {
  return std::min(65535.0, std::max(0.0, (raw - kBlack) * 65535.0 / (kWhite - kBlack) * wb_ratio));
}

TEST(ImageDecode, LinearRawDngIsLinearBlackSubtractedAndClipped) {
  const fs::path dir = testing::MakeTempDir("decode");
  const fs::path dng = dir / "ramp.dng";
  const DngSpec spec = RampSpec();
  ASSERT_TRUE(WriteDng(dng, spec).ok());
  auto decoded = DecodeImage(dng);
  ASSERT_TRUE(decoded.ok()) << decoded.status().ToString();
  const cv::Mat& image = decoded->image;
  ASSERT_EQ(image.type(), CV_16UC3);
  ASSERT_EQ(image.cols, spec.width);
  EXPECT_DOUBLE_EQ(decoded->metadata.black_level, kBlack);
  EXPECT_DOUBLE_EQ(decoded->metadata.white_level, kWhite);
  EXPECT_EQ(decoded->metadata.saturation_level, 65535);
  double max_error = 0;
  for (int x = 0; x < spec.width; ++x) {
    const cv::Vec3w p = image.at<cv::Vec3w>(1, x);  // B, G, R
    const double raw_r = spec.pixels[static_cast<size_t>((spec.width + x) * 3)];
    const double raw_g = spec.pixels[static_cast<size_t>((spec.width + x) * 3 + 1)];
    max_error = std::max({max_error, std::abs(p[2] - Expected(raw_r)), std::abs(p[1] - Expected(raw_g)),
                          std::abs(p[0] - Expected(kBlack + 3000))});
    if (raw_r >= kWhite) {
      EXPECT_EQ(p[2], 65535) << "saturated at x=" << x;
    }
  }
  std::printf("[ measured ] LinearRaw DNG: max |decoded - (v - black) * 65535 / (white - black)| = %.2f\n", max_error);
  EXPECT_LE(max_error, 1.0) << "linear within one output unit of 65535";
  EXPECT_EQ(image.at<cv::Vec3w>(0, 0)[2], 0) << "the black level maps to 0";
}

TEST(ImageDecode, FixedWhiteBalanceScalesChannelsByRatio) {
  const fs::path dir = testing::MakeTempDir("decode");
  const fs::path dng = dir / "ramp.dng";
  const DngSpec spec = RampSpec();
  ASSERT_TRUE(WriteDng(dng, spec).ok());
  DecodeOptions options;
  options.white_balance = {2.0, 1.0, 1.5, 1.0};  // R x2, B x1.5 relative to G
  auto decoded = DecodeImage(dng, options);
  ASSERT_TRUE(decoded.ok()) << decoded.status().ToString();
  double max_error = 0;
  for (int x = 0; x < 30; ++x) {  // below saturation even after x2
    const cv::Vec3w p = decoded->image.at<cv::Vec3w>(2, x);
    max_error =
        std::max({max_error, std::abs(p[2] - Expected(kBlack + 200.0 * x, 2.0)),
                  std::abs(p[1] - Expected(kBlack + 100.0 * x)), std::abs(p[0] - Expected(kBlack + 3000, 1.5))});
  }
  std::printf("[ measured ] white balance (2, 1, 1.5): max error %.2f output units\n", max_error);
  EXPECT_LE(max_error, 1.0);
}

TEST(ImageDecode, BayerDngHalfSizeKeepsEachCellsChannels) {
  const fs::path dir = testing::MakeTempDir("decode");
  DngSpec spec;
  spec.width = 64;
  spec.height = 32;
  spec.samples = 1;
  spec.black_level = kBlack;
  spec.white_level = kWhite;
  // RGGB cells whose R, G, B grow with the cell's column.
  for (int y = 0; y < spec.height; ++y) {
    for (int x = 0; x < spec.width; ++x) {
      const int cell = x / 2;
      const bool red = (y % 2 == 0) && (x % 2 == 0), blue = (y % 2 == 1) && (x % 2 == 1);
      const double v = red ? kBlack + 400.0 * cell : blue ? kBlack + 100.0 * cell : kBlack + 250.0 * cell;
      spec.pixels.push_back(static_cast<uint16_t>(v));
    }
  }
  spec.exposure_s = 1.0 / 125;
  spec.aperture_f = 8;
  spec.iso = 400;
  spec.focal_length_mm = 50;
  const fs::path dng = dir / "bayer.dng";
  ASSERT_TRUE(WriteDng(dng, spec).ok());
  DecodeOptions options;
  options.half_size = true;
  auto decoded = DecodeImage(dng, options);
  ASSERT_TRUE(decoded.ok()) << decoded.status().ToString();
  ASSERT_EQ(decoded->image.cols, spec.width / 2);
  ASSERT_EQ(decoded->image.rows, spec.height / 2);
  EXPECT_TRUE(decoded->metadata.half_size);
  double max_error = 0;
  for (int cell = 0; cell < spec.width / 2; ++cell) {
    const cv::Vec3w p = decoded->image.at<cv::Vec3w>(3, cell);
    max_error =
        std::max({max_error, std::abs(p[2] - Expected(kBlack + 400.0 * cell)),
                  std::abs(p[1] - Expected(kBlack + 250.0 * cell)), std::abs(p[0] - Expected(kBlack + 100.0 * cell))});
  }
  std::printf("[ measured ] Bayer DNG half size: max error %.2f output units\n", max_error);
  EXPECT_LE(max_error, 1.0);
  const FrameMetadata& m = decoded->metadata;
  EXPECT_NEAR(m.exposure_s, 1.0 / 125, 1e-6);
  EXPECT_NEAR(m.aperture_f, 8.0, 1e-6);
  EXPECT_NEAR(m.iso, 400.0, 1e-6);
  EXPECT_NEAR(m.focal_length_mm, 50.0, 1e-6);
}

TEST(ImageDecode, EightBitPngUsesInverseSrgb) {
  const fs::path dir = testing::MakeTempDir("decode");
  cv::Mat ramp(1, 256, CV_8UC3);
  for (int i = 0; i < 256; ++i) ramp.at<cv::Vec3b>(0, i) = cv::Vec3b(i, i, 255 - i);
  ASSERT_TRUE(cv::imwrite((dir / "ramp.png").string(), ramp));
  auto decoded = DecodeImage(dir / "ramp.png");
  ASSERT_TRUE(decoded.ok()) << decoded.status().ToString();
  ASSERT_EQ(decoded->image.type(), CV_16UC3);
  double max_error = 0;
  for (int i = 0; i < 256; ++i) {
    const double c = i / 255.0;
    const double srgb = c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4);  // IEC 61966-2-1
    max_error = std::max(max_error, std::abs(decoded->image.at<cv::Vec3w>(0, i)[0] - srgb * 65535.0));
  }
  std::printf("[ measured ] 8-bit inverse sRGB: max error %.3f output units\n", max_error);
  EXPECT_LE(max_error, 0.5) << "only the final rounding";
  EXPECT_EQ(decoded->metadata.source_bits, 8);

  DecodeOptions gamma;
  gamma.gamma_8bit = 2.2;
  auto decoded_gamma = DecodeImage(dir / "ramp.png", gamma);
  ASSERT_TRUE(decoded_gamma.ok());
  EXPECT_NEAR(decoded_gamma->image.at<cv::Vec3w>(0, 128)[0], std::pow(128 / 255.0, 2.2) * 65535.0, 0.5);
}

TEST(ImageDecode, SixteenBitPngIsLinearUnlessTold) {
  const fs::path dir = testing::MakeTempDir("decode");
  cv::Mat ramp(1, 1000, CV_16UC1);
  for (int i = 0; i < 1000; ++i) ramp.at<uint16_t>(0, i) = static_cast<uint16_t>(i * 65);
  ASSERT_TRUE(cv::imwrite((dir / "ramp16.png").string(), ramp));
  auto decoded = DecodeImage(dir / "ramp16.png");
  ASSERT_TRUE(decoded.ok());
  EXPECT_EQ(cv::norm(decoded->image, ramp, cv::NORM_INF), 0.0) << "16-bit data taken as linear, unchanged";
  DecodeOptions curve;
  curve.linear_16bit = false;
  auto curved = DecodeImage(dir / "ramp16.png", curve);
  ASSERT_TRUE(curved.ok());
  EXPECT_NEAR(curved->image.at<uint16_t>(0, 500), SrgbToLinear(500 * 65 / 65535.0) * 65535.0, 0.5);
}

// A JPEG with an EXIF block (libexif) inserted after SOI.
void WriteJpegWithExif(const fs::path& path, const cv::Mat& image) {
  testing::JpegExif exif;
  exif.exposure_time = {1, 250};
  exif.f_number = {56, 10};
  exif.focal_length = {85, 1};
  exif.iso = 800;
  ASSERT_TRUE(WriteFileAtomic(path, testing::JpegWithExif(image, exif)).ok());
}

TEST(ImageDecode, JpegExifAndInverseSrgb) {
  const fs::path dir = testing::MakeTempDir("decode");
  const cv::Mat gray(16, 16, CV_8UC3, cv::Scalar(128, 128, 128));
  WriteJpegWithExif(dir / "frame.jpg", gray);
  auto decoded = DecodeImage(dir / "frame.jpg");
  ASSERT_TRUE(decoded.ok()) << decoded.status().ToString();
  const FrameMetadata& m = decoded->metadata;
  EXPECT_EQ(m.format, "jpeg");
  EXPECT_NEAR(m.exposure_s, 1.0 / 250, 1e-12);
  EXPECT_NEAR(m.aperture_f, 5.6, 1e-12);
  EXPECT_NEAR(m.focal_length_mm, 85.0, 1e-12);
  EXPECT_EQ(m.iso, 800);
  // A flat JPEG decodes to 128 +- 1 code value; linear is the sRGB curve of that.
  const double v = decoded->image.at<cv::Vec3w>(8, 8)[1];
  EXPECT_GE(v, SrgbToLinear(127 / 255.0) * 65535.0 - 0.5);
  EXPECT_LE(v, SrgbToLinear(129 / 255.0) * 65535.0 + 0.5);
}

TEST(ImageDecode, TgaUncompressedAndRleWithBottomLeftOrigin) {
  const fs::path dir = testing::MakeTempDir("decode");
  // 2x2, 24-bit, bottom-left origin: the first stored row is the bottom one.
  const unsigned char header[18] = {0, 0, 2, 0, 0, 0, 0, 0, 0, 0, 0, 0, 2, 0, 2, 0, 24, 0};
  std::string tga(reinterpret_cast<const char*>(header), 18);
  const unsigned char bottom[6] = {10, 20, 30, 40, 50, 60}, top[6] = {200, 0, 0, 0, 0, 255};
  tga.append(reinterpret_cast<const char*>(bottom), 6).append(reinterpret_cast<const char*>(top), 6);
  ASSERT_TRUE(WriteFileAtomic(dir / "a.tga", tga).ok());
  auto decoded = DecodeImage(dir / "a.tga");
  ASSERT_TRUE(decoded.ok()) << decoded.status().ToString();
  const cv::Vec3w top_left = decoded->image.at<cv::Vec3w>(0, 0);
  EXPECT_NEAR(top_left[0], SrgbToLinear(200 / 255.0) * 65535.0, 0.5);  // B of the top row
  EXPECT_NEAR(decoded->image.at<cv::Vec3w>(1, 1)[2], SrgbToLinear(60 / 255.0) * 65535.0, 0.5);

  // RLE: one run of 4 identical grey pixels (type 11).
  const unsigned char rle_header[18] = {0, 0, 11, 0, 0, 0, 0, 0, 0, 0, 0, 0, 2, 0, 2, 0, 8, 0x20};
  std::string rle(reinterpret_cast<const char*>(rle_header), 18);
  rle += static_cast<char>(0x83);
  rle += static_cast<char>(100);
  ASSERT_TRUE(WriteFileAtomic(dir / "b.tga", rle).ok());
  auto grey = DecodeImage(dir / "b.tga");
  ASSERT_TRUE(grey.ok()) << grey.status().ToString();
  ASSERT_EQ(grey->image.type(), CV_16UC1);
  EXPECT_NEAR(grey->image.at<uint16_t>(1, 1), SrgbToLinear(100 / 255.0) * 65535.0, 0.5);
}

TEST(ImageDecode, BadInputsNameTheFileOrField) {
  const fs::path dir = testing::MakeTempDir("decode");
  ASSERT_TRUE(WriteFileAtomic(dir / "broken.dng", "not a dng at all").ok());
  auto broken = DecodeImage(dir / "broken.dng");
  EXPECT_EQ(broken.status().code(), StatusCode::kInvalidInput);
  EXPECT_NE(broken.status().message().find("broken.dng"), std::string::npos);
  DecodeOptions bad;
  bad.white_balance = {1, 1, 1};
  EXPECT_NE(bad.Check().message().find("decode.white_balance"), std::string::npos);
  bad = {};
  bad.raw_color = "xyz";
  EXPECT_NE(bad.Check().message().find("decode.raw_color"), std::string::npos);
  EXPECT_EQ(DecodeImage(dir / "missing.jpg").status().code(), StatusCode::kNotFound);
}

}  // namespace
}  // namespace m23
