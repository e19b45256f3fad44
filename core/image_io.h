// Images on disk: float normal maps (OpenEXR) with a JSON sidecar and a 16-bit PNG preview,
// float scalar images, and masks.
//
// In memory a normal map is a CV_32FC3 cv::Mat whose pixel (x, y, z) is the unit normal in the
// view's camera frame (core/conventions.h), with (0, 0, 0) where the mask is 0. Note that
// channel 0 is x: OpenCV's BGR order does not apply; WriteNormalMap and ReadNormalMap put x in
// the file's R channel so other tools display it as usual.
#pragma once

#include <filesystem>
#include <opencv2/core.hpp>

#include "core/status.h"

namespace m23 {

/// A normal map with its mask (CV_8U, 255 where the normal is valid).
struct NormalMap {
  cv::Mat normals;  ///< CV_32FC3, (x, y, z) per pixel.
  cv::Mat mask;     ///< CV_8UC1.
};

/// Writes `path` (.exr), a sidecar `path` with .json stating the convention, and a 16-bit PNG
/// preview `<stem>_preview.png` mapping each component from [-1, 1] to [0, 65535]. Atomic.
Status WriteNormalMap(const std::filesystem::path& path, const NormalMap& map);

/// Reads a normal map written by WriteNormalMap (or any 3-channel float EXR/TIFF with RGB = xyz
/// in our convention); the sidecar, when present, must name our frame. The mask is derived
/// from non-zero normals when `mask_path` is empty, read from it otherwise.
StatusOr<NormalMap> ReadNormalMap(const std::filesystem::path& path, const std::filesystem::path& mask_path = {});

/// Writes a 1-channel float image (.exr), atomically.
Status WriteFloatImage(const std::filesystem::path& path, const cv::Mat& image);
/// Reads a 1- or 3-channel float image.
StatusOr<cv::Mat> ReadFloatImage(const std::filesystem::path& path);

/// Writes an 8-bit mask as PNG (0 or 255), atomically.
Status WriteMask(const std::filesystem::path& path, const cv::Mat& mask);
/// Reads a mask (any 8- or 16-bit single-channel image; non-zero means valid) as CV_8U 0/255.
StatusOr<cv::Mat> ReadMask(const std::filesystem::path& path);

/// Decodes any image OpenCV reads (cv::imread `flags`). OpenCV bounds the size its header claims
/// (2^30 pixels) before decoding; every error, that one included, names the file.
StatusOr<cv::Mat> ReadImageFile(const std::filesystem::path& path, int flags);

/// Writes any 8- or 16-bit image through OpenCV (PNG, JPEG, ...), atomically.
Status WriteImage(const std::filesystem::path& path, const cv::Mat& image);

}  // namespace m23
