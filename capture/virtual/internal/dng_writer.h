// Writes DNG files with libtiff, as a camera would: the virtual rig's shots and the decoder's
// tests (so LibRaw's real DNG path runs).
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "core/status.h"

namespace m23 {

/// What to put in a DNG.
struct DngSpec {
  int width = 0;
  int height = 0;
  /// 3 for LinearRaw (RGB per pixel, interleaved), 1 for a Bayer CFA (RGGB) mosaic.
  int samples = 3;
  std::vector<uint16_t> pixels;    ///< width * height * samples raw values.
  double black_level = 0;          ///< BlackLevel (one value for all channels).
  uint32_t white_level = 65535;    ///< WhiteLevel.
  double exposure_s = 0;           ///< EXIF ExposureTime (0: not written).
  double aperture_f = 0;           ///< EXIF FNumber.
  uint16_t iso = 0;                ///< EXIF ISOSpeedRatings.
  double focal_length_mm = 0;      ///< EXIF FocalLength.
  std::string model = "Test DNG";  ///< TIFF Model (Make is "merge23d").
  std::string description;         ///< TIFF ImageDescription (empty: not written).
};

/// Writes `spec` as an uncompressed DNG 1.4 (not atomically: write to a temporary name).
Status WriteDng(const std::filesystem::path& path, const DngSpec& spec);

}  // namespace m23
