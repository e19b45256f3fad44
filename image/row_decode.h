// Decoding PNG and TIFF files a band of rows at a time (core/row_image.h), with the pixels
// DecodeImage gives for the same file and options: photometric stereo streams a view's frames
// through these instead of decoding each whole into a scratch file first (docs/photometric-stereo.md,
// "Tiling and memory").
//
// What reads by rows: PNG that is not interlaced (any bit depth and colour type; alpha dropped,
// grey with alpha as three equal channels, as DecodeImage does), and TIFF in strips with 8 or 16
// unsigned bits per sample, one grey or three RGB samples interleaved (and a fourth, dropped,
// unless it is an unassociated alpha), top-left orientation. Everything else (RAW, JPEG, TGA,
// interlaced PNG, tiled or planar TIFF, a file that is not what its extension says, ...) opens as
// nullptr: the caller decodes it whole. One difference is known and kept: OpenCV reads 8-bit TIFF
// through TIFFReadRGBA, which on a malformed file may return an image with black strips where
// this reader fails or reads the strip's bytes (found by fuzz/image_rows, which compares the two
// on PNG and 16-bit TIFF only).
#pragma once

#include <filesystem>
#include <memory>

#include "core/row_image.h"
#include "core/status.h"
#include "image/decode.h"

namespace m23 {

/// A reader for `path` (nullptr when it cannot be read by rows, see above); an error naming the
/// file when it is missing, not a regular file, its PNG or TIFF header is damaged, or it claims
/// more than 2^30 pixels or a side over 2^20.
StatusOr<std::unique_ptr<RowImageReader>> OpenRowDecoder(const std::filesystem::path& path,
                                                         const DecodeOptions& options = {});

/// OpenRowDecoder with `options`, as the opener photometric stereo takes.
RowReaderOpener RowDecoderOpener(const DecodeOptions& options = {});

}  // namespace m23
