// JPEG bytes with an EXIF block, for tests whose frames must say how they were exposed (the
// decoder reads EXIF through libexif; OpenCV writes none).
#pragma once

#include <opencv2/core.hpp>
#include <string>

namespace m23::testing {

/// A rational EXIF value num/den; den 0 leaves the tag out.
struct ExifRationalValue {
  unsigned num = 0, den = 0;
};

/// The EXIF fields to write (each left out when unset).
struct JpegExif {
  ExifRationalValue exposure_time;  ///< s, e.g. {1, 250}.
  ExifRationalValue f_number;       ///< e.g. {56, 10}.
  ExifRationalValue focal_length;   ///< mm.
  int iso = 0;                      ///< 0: left out.
};

/// `image` (8-bit) encoded as a JPEG at quality 100 with `exif` in an APP1 block after its SOI.
std::string JpegWithExif(const cv::Mat& image, const JpegExif& exif);

}  // namespace m23::testing
