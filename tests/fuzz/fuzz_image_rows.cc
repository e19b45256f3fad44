// OpenRowDecoder on arbitrary bytes as a PNG or a TIFF (the first byte picks one), every row read
// in bands: no crash, no read out of bounds; a reader it opens has the shape it promised, and
// rows it gives fill the band it was handed.
#include <cstddef>
#include <cstdint>
#include <opencv2/core.hpp>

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
  for (int y = 0; y < r.height();) {
    cv::Mat band(std::min(5, r.height() - y), r.width(), CV_16UC(r.channels()));
    if (!r.ReadNext(&band).ok()) return 0;
    y += band.rows;
    if (r.next_row() != y) m23::fuzz::Fail(name + ": next_row does not follow the rows read");
  }
  return 0;
}
