// OpenRowDecoder on arbitrary bytes as a PNG or a TIFF (the first byte picks one), every row read
// in bands: no crash, no read out of bounds; a reader it opens has a possible shape, counts its
// rows, repeats its error after a data error, and when both it and DecodeImage read the whole
// file (PNG, 16-bit TIFF), their pixels are the same.
#include <cstddef>
#include <cstdint>
#include <opencv2/core.hpp>

#include "image/decode.h"
#include "image/row_decode.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const std::string name = (data[0] & 1) ? "frame.tif" : "frame.png";
  const auto path = m23::fuzz::WriteScratch(name, std::string(reinterpret_cast<const char*>(data + 1), size - 1));
  auto reader = m23::OpenRowDecoder(path);
  if (!reader.ok() || !*reader) return 0;
  m23::RowImageReader& r = **reader;
  if (r.width() < 1 || r.height() < 1 || (r.channels() != 1 && r.channels() != 3) || r.next_row() != 0) {
    m23::fuzz::Fail(name + ": an opened reader has an impossible shape");
  }
  // Headers may claim up to 2^30 pixels; decode only what a fuzzing run can afford.
  if (static_cast<int64_t>(r.width()) * r.height() > (int64_t{1} << 22)) return 0;
  cv::Mat image(r.height(), r.width(), CV_16UC(r.channels()));
  for (int y = 0; y < r.height();) {
    cv::Mat band = image.rowRange(y, y + std::min(5, r.height() - y));
    const m23::Status status = r.ReadNext(&band);
    if (!status.ok()) {
      cv::Mat again = image.rowRange(y, y + 1);
      if (r.ReadNext(&again).message() != status.message()) {
        m23::fuzz::Fail(name + ": a reader did not repeat its data error");
      }
      return 0;
    }
    y += band.rows;
    if (r.next_row() != y) m23::fuzz::Fail(name + ": next_row does not follow the rows read");
  }
  // Pixels compared where both paths read the file through the same library calls: PNG, and 16-bit
  // TIFF. OpenCV reads 8-bit TIFF through TIFFReadRGBA, which treats malformed files its own way
  // (a strip it cannot read is left black; documented in image/row_decode.h).
  const auto whole = m23::DecodeImage(path);
  const bool comparable = name == "frame.png" || (whole.ok() && whole->metadata.source_bits == 16);
  if (comparable && whole.ok() &&
      (whole->image.size() != image.size() || whole->image.type() != image.type() ||
       cv::norm(whole->image, image, cv::NORM_INF) != 0)) {
    m23::fuzz::Fail(name + ": decoded by rows and whole, the pixels differ");
  }
  return 0;
}
