// Decoding by rows (image/row_decode.h) against decoding whole (DecodeImage) on files the tests
// write: every pixel equal, in bands of uneven heights, for PNG and TIFF of 8 and 16 bits with 1,
// 3 and 4 channels, under the default and the non-default curves; what cannot be read by rows
// opens as nullptr; damaged files give errors naming them.
#include "image/row_decode.h"

#include <gtest/gtest.h>
#include <png.h>
#include <tiffio.h>

#include <cstdio>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "tests/testing/testing.h"

namespace m23 {
namespace {
namespace fs = std::filesystem;

// Seeded noise over the whole range of the depth, with a gradient so compressors do some work.
cv::Mat Pattern(int depth, int channels, int width = 97, int height = 61) {
  cv::Mat image(height, width, CV_MAKETYPE(depth, channels));
  cv::RNG rng(1234 + depth * 10 + channels);
  rng.fill(image, cv::RNG::UNIFORM, 0, depth == CV_8U ? 256 : 65536);
  return image;
}

// Decodes `path` by rows in bands of 1, 7, 13, ... rows and returns the assembled image.
StatusOr<cv::Mat> ByRows(const fs::path& path, const DecodeOptions& options = {}) {
  M23_ASSIGN_OR_RETURN(std::unique_ptr<RowImageReader> reader, OpenRowDecoder(path, options));
  if (!reader) return InvalidInput(path.string() + ": not readable by rows");
  cv::Mat image(reader->height(), reader->width(), CV_16UC(reader->channels()));
  for (int band = 1; reader->next_row() < reader->height(); band += 6) {
    const int y0 = reader->next_row();
    cv::Mat rows(std::min(band, reader->height() - y0), reader->width(), image.type());
    M23_RETURN_IF_ERROR(reader->ReadNext(&rows));
    rows.copyTo(image.rowRange(y0, y0 + rows.rows));
  }
  return image;
}

double MaxDifference(const cv::Mat& a, const cv::Mat& b) {
  if (a.size() != b.size() || a.type() != b.type()) return 1e9;
  return cv::norm(a, b, cv::NORM_INF);
}

TEST(RowDecode, PngAndTiffByRowsEqualTheWholeDecode) {
  const fs::path dir = testing::MakeTempDir("row_decode");
  DecodeOptions curve;  // the non-default conversions: 8-bit through a power, 16-bit not linear
  curve.gamma_8bit = 2.2;
  curve.linear_16bit = false;
  int checked = 0;
  for (const char* ext : {".png", ".tif"}) {
    for (int depth : {CV_8U, CV_16U}) {
      for (int channels : {1, 3, 4}) {
        const fs::path path = dir / ("p" + std::to_string(depth) + "_" + std::to_string(channels) + ext);
        ASSERT_TRUE(cv::imwrite(path.string(), Pattern(depth, channels)));
        for (const DecodeOptions& options : {DecodeOptions(), curve}) {
          SCOPED_TRACE(path.string() + (options.linear_16bit ? " (defaults)" : " (curves)"));
          auto whole = DecodeImage(path, options);
          ASSERT_TRUE(whole.ok()) << whole.status().ToString();
          auto rows = ByRows(path, options);
          ASSERT_TRUE(rows.ok()) << rows.status().ToString();
          EXPECT_EQ(rows->channels(), channels == 1 ? 1 : 3);
          EXPECT_EQ(MaxDifference(*rows, whole->image), 0.0);
          ++checked;
        }
      }
    }
  }
  EXPECT_EQ(checked, 24);
}

// An interlaced PNG (written with libpng: OpenCV writes none) delivers its rows in seven passes.
void WriteInterlacedPng(const fs::path& path, int width, int height) {
  FILE* file = std::fopen(path.c_str(), "wb");
  ASSERT_NE(file, nullptr);
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png_create_info_struct(png);
  png_init_io(png, file);
  png_set_IHDR(png, info, width, height, 8, PNG_COLOR_TYPE_GRAY, PNG_INTERLACE_ADAM7, PNG_COMPRESSION_TYPE_DEFAULT,
               PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  std::vector<png_byte> pixels(static_cast<size_t>(width) * height);
  for (size_t i = 0; i < pixels.size(); ++i) pixels[i] = static_cast<png_byte>(i * 7);
  std::vector<png_bytep> rows(height);
  for (int y = 0; y < height; ++y) rows[y] = pixels.data() + static_cast<size_t>(y) * width;
  png_write_image(png, rows.data());
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  std::fclose(file);
}

// A PNG written by libpng with what OpenCV never writes: palettes, transparency chunks, grey with
// alpha, grey below 8 bits. Pixels from a fixed sequence.
void WritePng(const fs::path& path, int width, int height, int bit_depth, int color_type, bool trns) {
  FILE* file = std::fopen(path.c_str(), "wb");
  ASSERT_NE(file, nullptr);
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png_create_info_struct(png);
  png_init_io(png, file);
  png_set_IHDR(png, info, width, height, bit_depth, color_type, PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
               PNG_FILTER_TYPE_DEFAULT);
  if (color_type == PNG_COLOR_TYPE_PALETTE) {
    std::vector<png_color> palette(1 << bit_depth);
    for (size_t i = 0; i < palette.size(); ++i) {
      palette[i] = {static_cast<png_byte>(i * 37), static_cast<png_byte>(255 - i * 11), static_cast<png_byte>(i * 5)};
    }
    png_set_PLTE(png, info, palette.data(), static_cast<int>(palette.size()));
    if (trns) {
      std::vector<png_byte> alpha(palette.size(), 128);
      png_set_tRNS(png, info, alpha.data(), static_cast<int>(alpha.size()), nullptr);
    }
  } else if (trns) {
    png_color_16 value{};
    value.gray = 3;
    value.red = 3;
    png_set_tRNS(png, info, nullptr, 0, &value);
  }
  png_write_info(png, info);
  const size_t row_bytes = png_get_rowbytes(png, info);
  std::vector<png_byte> row(row_bytes);
  for (int y = 0; y < height; ++y) {
    for (size_t i = 0; i < row_bytes; ++i) row[i] = static_cast<png_byte>((i * 31 + y * 17) ^ (i >> 3));
    png_write_row(png, row.data());
  }
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  std::fclose(file);
}

// A TIFF written by libtiff: byte order ("b" big-endian, "l" little), samples, bits, and the kind
// of a fourth sample.
void WriteTiff(const fs::path& path, const char* order, int samples, int bits, int extra_kind = -1, int width = 37,
               int height = 23, int rows_per_strip = 5) {
  TIFF* tiff = TIFFOpen(path.c_str(), (std::string("w") + order).c_str());
  ASSERT_NE(tiff, nullptr);
  TIFFSetField(tiff, TIFFTAG_IMAGEWIDTH, width);
  TIFFSetField(tiff, TIFFTAG_IMAGELENGTH, height);
  TIFFSetField(tiff, TIFFTAG_SAMPLESPERPIXEL, samples);
  TIFFSetField(tiff, TIFFTAG_BITSPERSAMPLE, bits);
  TIFFSetField(tiff, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
  TIFFSetField(tiff, TIFFTAG_PHOTOMETRIC, samples == 1 ? PHOTOMETRIC_MINISBLACK : PHOTOMETRIC_RGB);
  TIFFSetField(tiff, TIFFTAG_COMPRESSION, COMPRESSION_LZW);
  TIFFSetField(tiff, TIFFTAG_ROWSPERSTRIP, rows_per_strip);
  if (extra_kind >= 0) {
    const uint16_t kind = static_cast<uint16_t>(extra_kind);
    TIFFSetField(tiff, TIFFTAG_EXTRASAMPLES, 1, &kind);
  }
  std::vector<uint8_t> row(static_cast<size_t>(width) * samples * bits / 8);
  for (int y = 0; y < height; ++y) {
    for (size_t i = 0; i < row.size(); ++i) row[i] = static_cast<uint8_t>(i * 13 + y * 7);
    ASSERT_EQ(TIFFWriteScanline(tiff, row.data(), y, 0), 1);
  }
  TIFFClose(tiff);
}

// Files OpenCV does not write, each read by rows and whole: the same pixels.
TEST(RowDecode, PalettesTransparencyLowBitGreyAndBigEndianTiffEqualTheWholeDecode) {
  const fs::path dir = testing::MakeTempDir("row_decode");
  struct Png {
    const char* name;
    int bits, type;
    bool trns;
  };
  const Png pngs[] = {{"palette.png", 8, PNG_COLOR_TYPE_PALETTE, false},
                      {"palette_trns.png", 4, PNG_COLOR_TYPE_PALETTE, true},
                      {"grey_trns.png", 8, PNG_COLOR_TYPE_GRAY, true},
                      {"grey_alpha.png", 8, PNG_COLOR_TYPE_GRAY_ALPHA, false},
                      {"grey_alpha16.png", 16, PNG_COLOR_TYPE_GRAY_ALPHA, false},
                      {"grey1.png", 1, PNG_COLOR_TYPE_GRAY, false},
                      {"grey2.png", 2, PNG_COLOR_TYPE_GRAY, false},
                      {"rgb_trns16.png", 16, PNG_COLOR_TYPE_RGB, true}};
  std::vector<fs::path> files;
  for (const Png& p : pngs) {
    WritePng(dir / p.name, 41, 19, p.bits, p.type, p.trns);
    files.push_back(dir / p.name);
  }
  WriteTiff(dir / "big16.tif", "b", 3, 16);
  WriteTiff(dir / "big8grey.tif", "b", 1, 8);
  WriteTiff(dir / "rgba16_assoc.tif", "l", 4, 16, EXTRASAMPLE_ASSOCALPHA);
  WriteTiff(dir / "rgba8_assoc.tif", "l", 4, 8, EXTRASAMPLE_ASSOCALPHA);
  // One strip over the strip buffer's 16 MB: read by scanlines (RGBA 18 MB, grey 20 MB).
  WriteTiff(dir / "one_strip16.tif", "l", 4, 16, EXTRASAMPLE_ASSOCALPHA, 1500, 1500, 1500);
  WriteTiff(dir / "one_strip8grey.tif", "l", 1, 8, -1, 4500, 4500, 4500);
  for (const char* name :
       {"big16.tif", "big8grey.tif", "rgba16_assoc.tif", "rgba8_assoc.tif", "one_strip16.tif", "one_strip8grey.tif"}) {
    files.push_back(dir / name);
  }
  for (const fs::path& path : files) {
    SCOPED_TRACE(path.string());
    auto whole = DecodeImage(path);
    ASSERT_TRUE(whole.ok()) << whole.status().ToString();
    auto rows = ByRows(path);
    ASSERT_TRUE(rows.ok()) << rows.status().ToString();
    EXPECT_EQ(MaxDifference(*rows, whole->image), 0.0);
  }
}

TEST(RowDecode, WhatCannotBeReadByRowsOpensAsNothing) {
  const fs::path dir = testing::MakeTempDir("row_decode");
  WriteInterlacedPng(dir / "interlaced.png", 40, 30);
  ASSERT_TRUE(cv::imwrite((dir / "frame.jpg").string(), Pattern(CV_8U, 3)));
  // RGBA with an unassociated alpha: OpenCV's 8-bit reader multiplies the colours by it.
  WriteTiff(dir / "rgba8_unassoc.tif", "l", 4, 8, EXTRASAMPLE_UNASSALPHA);
  WriteTiff(dir / "rgba16_unassoc.tif", "l", 4, 16, EXTRASAMPLE_UNASSALPHA);
  // Not what the extension says: left to the whole decode, which names what is wrong.
  std::ofstream(dir / "text.png") << "this is not a PNG";
  std::ofstream(dir / "text.tif") << "this is not a TIFF";
  for (const char* name :
       {"interlaced.png", "frame.jpg", "rgba8_unassoc.tif", "rgba16_unassoc.tif", "text.png", "text.tif"}) {
    auto reader = OpenRowDecoder(dir / name);
    ASSERT_TRUE(reader.ok()) << name << ": " << reader.status().ToString();
    EXPECT_EQ(*reader, nullptr) << name;
  }
  // ... and the whole decode still reads the interlaced file.
  EXPECT_TRUE(DecodeImage(dir / "interlaced.png").ok());
}

TEST(RowDecode, DamagedFilesNameTheFile) {
  const fs::path dir = testing::MakeTempDir("row_decode");
  // A missing file, a folder under an image name, and a header claiming a side over 2^20 (which
  // OpenCV refuses too): errors at open, before anything is sized by the claim.
  fs::create_directory(dir / "folder.tif");
  WriteTiff(dir / "wide.tif", "l", 1, 8, -1, (1 << 20) + 1, 1);
  for (const char* name : {"missing.png", "folder.tif", "wide.tif"}) {
    auto reader = OpenRowDecoder(dir / name);
    ASSERT_FALSE(reader.ok()) << name;
    EXPECT_NE(reader.status().message().find(name), std::string::npos) << reader.status().message();
  }
  // Cut in the middle of the pixel data: the header opens, and the rows past the cut fail with the
  // file named (never a crash, never rows made up).
  for (const char* ext : {".png", ".tif"}) {
    const fs::path path = dir / (std::string("cut") + ext);
    ASSERT_TRUE(cv::imwrite(path.string(), Pattern(CV_16U, 3, 300, 200)));
    if (std::string(ext) == ".tif") {
      // The TIFF's directory follows the strips in OpenCV's files: cut a strip's data instead, by
      // overwriting the middle of the file, which LZW then cannot decode.
      std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
      f.seekp(static_cast<std::streamoff>(fs::file_size(path) / 2));
      const std::string junk(4096, '\xff');
      f.write(junk.data(), static_cast<std::streamsize>(junk.size()));
    } else {
      fs::resize_file(path, fs::file_size(path) / 2);
    }
    auto reader = OpenRowDecoder(path);
    ASSERT_TRUE(reader.ok()) << reader.status().ToString();
    ASSERT_NE(*reader, nullptr);
    Status status = Status::Ok();
    cv::Mat band(10, 300, CV_16UC3);
    for (int y = 0; y < 200 && status.ok(); y += 10) status = (*reader)->ReadNext(&band);
    ASSERT_FALSE(status.ok()) << path;
    EXPECT_NE(status.message().find(path.string()), std::string::npos) << status.message();
    // The decoder is not used past its error: the same error again.
    EXPECT_EQ((*reader)->ReadNext(&band).message(), status.message());
  }
}

TEST(RowDecode, RowsPastTheEndOrOfAnotherShapeAreRefused) {
  const fs::path dir = testing::MakeTempDir("row_decode");
  ASSERT_TRUE(cv::imwrite((dir / "a.png").string(), Pattern(CV_8U, 1, 20, 10)));
  auto reader = OpenRowDecoder(dir / "a.png");
  ASSERT_TRUE(reader.ok() && *reader);
  cv::Mat too_many(11, 20, CV_16UC1), wrong_type(5, 20, CV_16UC3), fine(10, 20, CV_16UC1);
  EXPECT_FALSE((*reader)->ReadNext(&too_many).ok());
  EXPECT_FALSE((*reader)->ReadNext(&wrong_type).ok());
  EXPECT_TRUE((*reader)->ReadNext(&fine).ok());
  cv::Mat one(1, 20, CV_16UC1);
  const Status past = (*reader)->ReadNext(&one);
  EXPECT_FALSE(past.ok());
  EXPECT_NE(past.message().find("a.png"), std::string::npos) << past.message();
}

}  // namespace
}  // namespace m23
