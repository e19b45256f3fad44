#include "capture/virtual/internal/dng_writer.h"

#include <tiffio.h>

#include <algorithm>

namespace m23 {

Status WriteDng(const std::filesystem::path& path, const DngSpec& spec) {
  TIFF* tif = TIFFOpen(path.c_str(), "w");
  if (spec.width <= 0 || spec.height <= 0 || (spec.samples != 1 && spec.samples != 3) ||
      spec.pixels.size() != static_cast<size_t>(spec.width) * spec.height * spec.samples) {
    return InvalidInput("DNG " + path.string() + ": pixels do not match width x height x samples");
  }
  if (!tif) return IoError("cannot create the DNG " + path.string());
  uint64_t exif_offset = 0;
  const bool exif = spec.exposure_s > 0 || spec.aperture_f > 0 || spec.iso > 0 || spec.focal_length_mm > 0;
  if (exif) {
    // The EXIF IFD first, then IFD0 pointing at it.
    TIFFCreateEXIFDirectory(tif);
    if (spec.exposure_s > 0) TIFFSetField(tif, EXIFTAG_EXPOSURETIME, spec.exposure_s);
    if (spec.aperture_f > 0) TIFFSetField(tif, EXIFTAG_FNUMBER, spec.aperture_f);
    if (spec.iso > 0) {
      const uint16_t iso = spec.iso;
      TIFFSetField(tif, EXIFTAG_ISOSPEEDRATINGS, 1, &iso);
    }
    if (spec.focal_length_mm > 0) TIFFSetField(tif, EXIFTAG_FOCALLENGTH, spec.focal_length_mm);
    if (!TIFFWriteCustomDirectory(tif, &exif_offset)) {
      TIFFClose(tif);
      return IoError("cannot write the EXIF directory of " + path.string());
    }
    TIFFCreateDirectory(tif);
  }
  const uint8_t version[4] = {1, 4, 0, 0};
  const uint8_t backward[4] = {1, 1, 0, 0};
  TIFFSetField(tif, TIFFTAG_SUBFILETYPE, 0);
  TIFFSetField(tif, TIFFTAG_IMAGEWIDTH, spec.width);
  TIFFSetField(tif, TIFFTAG_IMAGELENGTH, spec.height);
  TIFFSetField(tif, TIFFTAG_BITSPERSAMPLE, 16);
  TIFFSetField(tif, TIFFTAG_SAMPLESPERPIXEL, spec.samples);
  TIFFSetField(tif, TIFFTAG_COMPRESSION, COMPRESSION_NONE);
  TIFFSetField(tif, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
  TIFFSetField(tif, TIFFTAG_ROWSPERSTRIP, spec.height);
  TIFFSetField(tif, TIFFTAG_ORIENTATION, ORIENTATION_TOPLEFT);
  TIFFSetField(tif, TIFFTAG_MAKE, "merge23d");
  TIFFSetField(tif, TIFFTAG_MODEL, spec.model.c_str());
  if (!spec.description.empty()) TIFFSetField(tif, TIFFTAG_IMAGEDESCRIPTION, spec.description.c_str());
  TIFFSetField(tif, TIFFTAG_DNGVERSION, version);
  TIFFSetField(tif, TIFFTAG_DNGBACKWARDVERSION, backward);
  const std::string unique = "merge23d " + spec.model;
  TIFFSetField(tif, TIFFTAG_UNIQUECAMERAMODEL, unique.c_str());
  if (spec.samples == 1) {
    const uint16_t dim[2] = {2, 2};
    const uint8_t pattern[4] = {0, 1, 1, 2};  // R G / G B
    TIFFSetField(tif, TIFFTAG_PHOTOMETRIC, PHOTOMETRIC_CFA);
    TIFFSetField(tif, TIFFTAG_CFAREPEATPATTERNDIM, dim);
    TIFFSetField(tif, TIFFTAG_CFAPATTERN, 4, pattern);
  } else {
    TIFFSetField(tif, TIFFTAG_PHOTOMETRIC, 34892);  // LinearRaw
  }
  const float identity[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  TIFFSetField(tif, TIFFTAG_COLORMATRIX1, 9, identity);
  TIFFSetField(tif, TIFFTAG_CALIBRATIONILLUMINANT1, 21);  // D65
  const float neutral[3] = {1, 1, 1};
  TIFFSetField(tif, TIFFTAG_ASSHOTNEUTRAL, 3, neutral);
  std::vector<float> black(static_cast<size_t>(spec.samples), static_cast<float>(spec.black_level));
  TIFFSetField(tif, TIFFTAG_BLACKLEVEL, spec.samples, black.data());
  std::vector<uint32_t> white(static_cast<size_t>(spec.samples), spec.white_level);
  TIFFSetField(tif, TIFFTAG_WHITELEVEL, spec.samples, white.data());
  if (exif) TIFFSetField(tif, TIFFTAG_EXIFIFD, exif_offset);
  std::vector<uint16_t> row(static_cast<size_t>(spec.width * spec.samples));
  for (int y = 0; y < spec.height; ++y) {
    std::copy_n(spec.pixels.begin() + static_cast<long>(y) * spec.width * spec.samples, row.size(), row.begin());
    if (TIFFWriteScanline(tif, row.data(), static_cast<uint32_t>(y), 0) < 0) {
      TIFFClose(tif);
      return IoError("cannot write row " + std::to_string(y) + " of " + path.string());
    }
  }
  const bool ok = TIFFWriteDirectory(tif);
  TIFFClose(tif);
  return ok ? Status::Ok() : IoError("cannot write the DNG directory of " + path.string());
}

}  // namespace m23
