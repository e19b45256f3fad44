// Decoding captured frames into linear 16-bit images with their exposure metadata.
//
// Conventions (docs/camera.md, "Decoding"):
//  - Output is CV_16UC3 (CV_16UC1 for single-channel inputs) in OpenCV's B, G, R channel order,
//    proportional to scene radiance: 0 is black, `saturation_level` the clipping level.
//  - RAW (DNG, CR2, NEF, ARW, ...): LibRaw with gamma 1, no auto-brightening, no camera or auto
//    white balance but the fixed multipliers of DecodeOptions, black level subtracted, highlights
//    clipped, the camera's colour space kept ("raw") unless "srgb" is asked for. A raw value v
//    becomes (v - black) * 65535 / (white - black) * wb / min(wb), clipped to 65535.
//  - 8-bit JPEG/PNG/TIFF/TGA: the inverse sRGB curve (or v^gamma when `gamma_8bit` > 0), scaled
//    to 0..65535. 16-bit PNG/TIFF: taken as linear unless `linear_16bit` is false.
//  - Metadata: exposure time, ISO, aperture and focal length from LibRaw (RAW) or the EXIF
//    block (libexif, JPEG); 0 when the file does not say.
#pragma once

#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "core/config.h"
#include "core/status.h"

namespace m23 {

/// How to decode. Every field has a default; Check() names a bad field.
struct DecodeOptions {
  /// Fixed white-balance multipliers for RAW, in R, G, B, G2 order (never the camera's or auto).
  std::vector<double> white_balance = {1.0, 1.0, 1.0, 1.0};
  bool half_size = false;         ///< RAW: one pixel per 2x2 Bayer cell (no demosaicing).
  std::string raw_color = "raw";  ///< RAW: "raw" (camera RGB, no matrix) or "srgb" (linear sRGB).
  double gamma_8bit = 0.0;        ///< 8-bit inputs: 0 for the sRGB curve, else v^gamma_8bit (> 0).
  bool linear_16bit = true;       ///< 16-bit inputs: true takes them as linear; false applies the curve.

  Status Check() const;
};

/// Reads DecodeOptions from a TOML table (keys as the field names). Check() is not called.
void ReadDecodeOptions(ConfigSection section, DecodeOptions* options);

/// What a frame's file says about how it was taken, and how it was decoded.
struct FrameMetadata {
  double exposure_s = 0;         ///< Exposure time, seconds (0: unknown).
  double iso = 0;                ///< ISO speed (0: unknown).
  double aperture_f = 0;         ///< f-number (0: unknown).
  double focal_length_mm = 0;    ///< Focal length, mm (0: unknown).
  std::string make;              ///< Camera maker, when the file says.
  std::string model;             ///< Camera model, when the file says.
  std::string format;            ///< "raw", "jpeg", "png", "tiff" or "tga".
  int source_bits = 0;           ///< Bits per sample of the source (RAW: of the sensor data's range).
  double black_level = 0;        ///< RAW: mean black level subtracted, in raw units (else 0).
  double white_level = 0;        ///< RAW: raw value of sensor saturation; 255 or 65535 for others.
  int saturation_level = 65535;  ///< Output value at and above which a pixel is clipped.
  bool half_size = false;        ///< Whether the RAW was decoded at half size.
};

/// A decoded frame.
struct DecodedImage {
  cv::Mat image;           ///< CV_16UC3 (B, G, R) or CV_16UC1, linear.
  FrameMetadata metadata;  ///< Exposure and decoding facts.
};

/// Decodes any supported file, choosing RAW or the other path by extension. InvalidInput naming
/// the file when it cannot be decoded.
StatusOr<DecodedImage> DecodeImage(const std::filesystem::path& path, const DecodeOptions& options = {});

/// Decodes a RAW file through LibRaw.
StatusOr<DecodedImage> DecodeRaw(const std::filesystem::path& path, const DecodeOptions& options = {});

/// The inverse sRGB curve (IEC 61966-2-1), from a non-linear value in [0, 1] to linear [0, 1].
double SrgbToLinear(double v);

/// Whether a path has a RAW extension that LibRaw should decode.
bool IsRawFile(const std::filesystem::path& path);

}  // namespace m23
