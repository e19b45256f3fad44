// An image read a band of rows at a time, top to bottom, so that a consumer of many images (the
// photometric stack of a view's 32 frames) holds a band of each instead of each whole image.
//
// The interface lives here, below both sides: image/row_decode.h opens PNG and TIFF files so, and
// reconstruct/photometric streams the frames of a view through it, neither seeing the other.
#pragma once

#include <filesystem>
#include <functional>
#include <memory>
#include <opencv2/core.hpp>

#include "core/status.h"

namespace m23 {

/// One image decoded sequentially by rows. Pixels follow image/decode.h's conventions: CV_16UC1
/// or CV_16UC3 (B, G, R), linear, `saturation_level` the clipping level. Not thread-safe; several
/// readers may be used on several threads at once.
class RowImageReader {
 public:
  virtual ~RowImageReader() = default;
  virtual int width() const = 0;
  virtual int height() const = 0;
  virtual int channels() const = 0;  ///< 1 or 3 (B, G, R).
  virtual int saturation_level() const = 0;
  /// Rows decoded so far (the next row `ReadNext` gives).
  virtual int next_row() const = 0;
  /// Decodes the next `out->rows` rows into `*out` (already `rows` x width, CV_16UC(channels)).
  /// An error names the file and what is wrong with its data; after an error the reader is
  /// unusable.
  virtual Status ReadNext(cv::Mat* out) = 0;
};

/// Opens a file for reading by rows: a reader, or nullptr when the file's format or layout cannot
/// be read by rows (RAW, JPEG, an interlaced PNG, a tiled TIFF: the caller decodes it whole); an
/// error naming the file when it is missing or not a readable image.
using RowReaderOpener = std::function<StatusOr<std::unique_ptr<RowImageReader>>(const std::filesystem::path& path)>;

}  // namespace m23
