// The one place where 8- and 16-bit code values of a non-RAW file become linear 16-bit values
// (image/decode.h, "Conventions"): whole images (DecodeImage) and bands of rows (row_decode.h)
// go through the same table.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "image/decode.h"

namespace m23::image_internal {

/// Code values of `bits` (8 or 16) bits per sample to linear 16-bit: 8-bit through the inverse
/// sRGB curve (or v^gamma_8bit), 16-bit unchanged when `linear_16bit`, else through the curve.
class Linearizer {
 public:
  Linearizer(int bits, const DecodeOptions& options);
  /// `in` CV_8UC(n) or CV_16UC(n) of the bits given; `out` CV_16UC(n) of its size (allocated
  /// when it is not; an empty `out` of a linear 16-bit `in` shares its pixels). `out` may be `in`
  /// for 16-bit.
  void Apply(const cv::Mat& in, cv::Mat* out) const;

 private:
  int bits_;
  bool identity_;                // 16-bit linear: a copy
  std::vector<uint16_t> table_;  // 256 or 65536 entries
};

}  // namespace m23::image_internal
