// `merge23d ps`: photometric stereo of one view from an image list and a light file.
//
//   merge23d ps --images LIST --lights FILE [--mask M] [--ambient A] [--method l2|robust]
//               --out DIR [--json] [--truth NORMALS]
//
// A capture session's views go through `merge23d process` instead (pipeline/process.h), which
// calibrates the lights from the spheres first.
#pragma once

#include <filesystem>
#include <ostream>
#include <string>
#include <vector>

#include "core/status.h"
#include "reconstruct/photometric/photometric_stereo.h"

namespace m23 {

/// The command's arguments, as the CLI parsed them.
struct PsCommandArgs {
  /// A list file (one path per line, relative to the list's folder; an optional first line with
  /// the count, and after the counted images an optional mask path, as the UW lists have), or a
  /// glob whose last component holds `*` or `?` (sorted by name).
  std::string images;
  /// Light file in any format ReadLightFile accepts.
  std::string lights;
  /// Object mask (any 8- or 16-bit image, non-zero = object); empty: the list's mask, else none.
  std::string mask;
  /// Ambient frame (all lights off) subtracted from every image; empty: none.
  std::string ambient;
  /// Output folder for normals.exr, albedo.exr, mask.png, confidence.exr, previews, ps.json.
  std::string out;
  /// Print a JSON summary on `out` instead of one line of text.
  bool json = false;
  /// Ground-truth normal map (ReadNormalMap); adds angular errors to the summary.
  std::string truth;
  /// Solver options; `options.method` is the `--method` flag ("robust" by default).
  PsOptions options;
  /// Decodes one image file into linear 16-bit (apps passes drivers/camera's DecodeImage). Required.
  ImageDecoder decode;
  /// Opens PNG and TIFF images for decoding by rows (apps passes image/row_decode.h's
  /// RowDecoderOpener): no scratch file, decoding overlapped with the solve. Optional.
  RowReaderOpener open_rows;
};

/// Runs the command; the summary goes to `out` (JSON with --json: pixels, seconds, rejected,
/// lights, method, mean_inliers, usable, and with --truth mean_angular_error_deg,
/// median_angular_error_deg, p95_angular_error_deg, truth_pixels). Errors name the file.
Status RunPsCommand(const PsCommandArgs& args, std::ostream& out);

/// An image list (see PsCommandArgs::images) resolved to existing files; `*mask` receives the
/// list's mask entry when it has one. NotFound naming the list and line for a missing file.
StatusOr<std::vector<std::filesystem::path>> ReadImageList(const std::string& spec, std::filesystem::path* mask);

/// Reads a mask of any 8- or 16-bit, 1- to 4-channel image (non-zero in any channel = object)
/// as CV_8U 0/255, through `decode` when given (it reads TGA, which OpenCV does not), else
/// OpenCV. The UW masks are 24-bit TGA, which core's ReadMask does not take.
StatusOr<cv::Mat> ReadAnyMask(const std::filesystem::path& path, const ImageDecoder& decode = {});

}  // namespace m23
