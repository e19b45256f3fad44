#include "image/row_decode.h"

#include <png.h>
#include <tiffio.h>

#include <csetjmp>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/file_names.h"
#include "core/file_util.h"
#include "image/internal/linearize.h"

namespace m23 {
namespace fs = std::filesystem;
namespace {

// The bounds OpenCV's readers put on a header's claim (CV_IO_MAX_IMAGE_PIXELS, and 2^20 a side),
// so that a file the whole decode refuses is refused here too, before any buffer is sized by it.
constexpr uint64_t kMaxPixels = uint64_t{1} << 30;
constexpr uint64_t kMaxSide = uint64_t{1} << 20;

Status CheckClaimedSize(const std::string& name, uint64_t width, uint64_t height) {
  if (width * height <= kMaxPixels && width <= kMaxSide && height <= kMaxSide) return Status::Ok();
  return InvalidInput(name + ": the image header claims " + std::to_string(width) + " x " + std::to_string(height) +
                      " pixels (more than 2^30, or a side over 2^20); corrupt, or not an image this program can "
                      "hold");
}

// What both readers share: the shape, the linearising table and the band of code values.
class RowReaderBase : public RowImageReader {
 public:
  int width() const override { return width_; }
  int height() const override { return height_; }
  int channels() const override { return channels_; }
  int saturation_level() const override { return 65535; }
  int next_row() const override { return next_row_; }
  RowReaderBase(std::string name, const DecodeOptions& options) : name_(std::move(name)), options_(options) {}

 protected:
  // Checks `out` against the rows left; returns the buffer the file's code values go to (`out`
  // itself when they are linear 16-bit already). After a data error, that error again: the
  // decoder's state is not to be used past it.
  StatusOr<cv::Mat*> Target(cv::Mat* out) {
    if (!failure_.ok()) return failure_;
    if (!linearizer_) return Failed(name_ + ": row reader used before it was set up");
    if (out->cols != width_ || out->type() != CV_16UC(channels_) || out->rows < 1 || out->rows > height_ - next_row_) {
      return InvalidInput(name_ + ": rows asked beyond the image, or into a buffer of another shape");
    }
    if (bits_ == 16 && options_.linear_16bit) return out;
    codes_.create(out->rows, width_, CV_MAKETYPE(bits_ == 8 ? CV_8U : CV_16U, channels_));
    return &codes_;
  }
  void Finish(const cv::Mat& codes, cv::Mat* out) {
    if (&codes != out) linearizer_->Apply(codes, out);
    next_row_ += out->rows;
  }
  Status DataError(const std::string& what) {
    failure_ = InvalidInput(name_ + ": " + what);
    return failure_;
  }
  void SetUp(int width, int height, int channels, int bits) {
    width_ = width;
    height_ = height;
    channels_ = channels;
    bits_ = bits;
    linearizer_.emplace(bits, options_);
  }

  std::string name_;
  DecodeOptions options_;
  int width_ = 0, height_ = 0, channels_ = 0, bits_ = 0, next_row_ = 0;
  std::optional<image_internal::Linearizer> linearizer_;
  cv::Mat codes_;
  Status failure_ = Status::Ok();
};

// libpng's progressive row API, with the transformations OpenCV's PNG reader applies for
// IMREAD_UNCHANGED (swap to host order, palette to RGB, grey below 8 bits to 8, B-G-R order), and
// alpha stripped as DecodeImage's BGRA-to-BGR does. libpng reports errors by longjmp to the
// setjmp of the calling function; nothing with a destructor lives between the two.
class PngRowReader final : public RowReaderBase {
 public:
  ~PngRowReader() override {
    if (png_) png_destroy_read_struct(&png_, info_ ? &info_ : nullptr, nullptr);
    if (file_) std::fclose(file_);
  }

  Status ReadNext(cv::Mat* out) override {
    M23_ASSIGN_OR_RETURN(cv::Mat * codes, Target(out));
    const bool last = next_row_ + codes->rows == height_;
    if (setjmp(png_jmpbuf(png_))) return DataError("PNG data: " + error_);
    for (int r = 0; r < codes->rows; ++r) png_read_row(png_, codes->ptr(r), nullptr);
    if (last) png_read_end(png_, nullptr);  // the chunks after the pixels, checked as the whole decode does
    Finish(*codes, out);
    return Status::Ok();
  }

  using RowReaderBase::RowReaderBase;

  static void OnError(png_structp png, png_const_charp message) {
    static_cast<PngRowReader*>(png_get_error_ptr(png))->error_ = message ? message : "unknown error";
    png_longjmp(png, 1);
  }
  static void OnWarning(png_structp, png_const_charp) {}  // as OpenCV's reader: warnings are not errors

  // Whether the file reads by rows; an error when its PNG header is damaged. A file that is not a
  // PNG at all is left to the whole decode, which names what it is or is not.
  StatusOr<bool> ReadHeader(const fs::path& path) {
    file_ = std::fopen(path.c_str(), "rb");
    if (!file_) return IoError(name_ + ": cannot open: " + std::strerror(errno));
    png_byte signature[8];
    if (std::fread(signature, 1, 8, file_) != 8 || png_sig_cmp(signature, 0, 8) != 0) return false;
    png_ = png_create_read_struct(PNG_LIBPNG_VER_STRING, this, &OnError, &OnWarning);
    if (png_) info_ = png_create_info_struct(png_);
    if (!png_ || !info_) return Failed(name_ + ": libpng could not allocate its state");
    if (setjmp(png_jmpbuf(png_))) return InvalidInput(name_ + ": cannot be decoded as png: " + error_);
    png_init_io(png_, file_);
    png_set_sig_bytes(png_, 8);
    png_read_info(png_, info_);
    png_uint_32 width = 0, height = 0;
    int bit_depth = 0, color_type = 0, interlace = 0;
    png_get_IHDR(png_, info_, &width, &height, &bit_depth, &color_type, &interlace, nullptr, nullptr);
    M23_RETURN_IF_ERROR(CheckClaimedSize(name_, width, height));
    if (interlace != PNG_INTERLACE_NONE) return false;  // its rows arrive in seven passes
    if (bit_depth == 16) png_set_swap(png_);            // host order (x86 is little-endian)
    png_set_strip_alpha(png_);
    if (color_type == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(png_);
    if ((color_type & PNG_COLOR_MASK_COLOR) == 0 && bit_depth < 8) png_set_expand_gray_1_2_4_to_8(png_);
    const bool colour = (color_type & PNG_COLOR_MASK_COLOR) != 0 || color_type == PNG_COLOR_TYPE_GRAY_ALPHA;
    if (color_type & PNG_COLOR_MASK_COLOR) png_set_bgr(png_);
    if (color_type == PNG_COLOR_TYPE_GRAY_ALPHA) png_set_gray_to_rgb(png_);
    png_read_update_info(png_, info_);
    const int channels = colour ? 3 : 1, bits = bit_depth == 16 ? 16 : 8;
    if (png_get_channels(png_, info_) != channels ||
        png_get_rowbytes(png_, info_) != static_cast<size_t>(width) * channels * (bits / 8)) {
      return false;  // a layout the transformations above did not bring to ours: decode it whole
    }
    SetUp(static_cast<int>(width), static_cast<int>(height), channels, bits);
    return true;
  }

 private:
  FILE* file_ = nullptr;
  png_structp png_ = nullptr;
  png_infop info_ = nullptr;
  std::string error_;
};

// libtiff on a strip-organised file, a strip (up to kMaxStripBytes) or a scanline at a time.
// Errors go to this reader through libtiff's per-file handlers (TIFFOpenExt), not to stderr.
class TiffRowReader final : public RowReaderBase {
 public:
  ~TiffRowReader() override {
    if (tiff_) TIFFClose(tiff_);
  }

  Status ReadNext(cv::Mat* out) override {
    M23_ASSIGN_OR_RETURN(cv::Mat * codes, Target(out));
    const int bytes = bits_ / 8;
    for (int r = 0; r < codes->rows; ++r) {
      uint8_t* dst = codes->ptr(r);
      M23_ASSIGN_OR_RETURN(const uint8_t* row,
                           RowSamples(next_row_ + r, samples_ == channels_ ? dst : scanline_.data()));
      if (channels_ == 1) {  // grey is one sample (checked at open)
        if (row != dst) std::memcpy(dst, row, scanline_bytes_);
        continue;
      }
      // R, G, B(, extra) to B, G, R, in place or from the strip or scanline buffer.
      for (int x = 0; x < width_; ++x) {
        const uint8_t* s = row + static_cast<size_t>(x) * samples_ * bytes;
        uint8_t* d = dst + static_cast<size_t>(x) * 3 * bytes;
        uint8_t pixel[6];
        std::memcpy(pixel, s, 3 * bytes);
        std::memcpy(d, pixel + 2 * bytes, bytes);
        std::memcpy(d + bytes, pixel + bytes, bytes);
        std::memcpy(d + 2 * bytes, pixel, bytes);
      }
    }
    Finish(*codes, out);
    return Status::Ok();
  }

  using RowReaderBase::RowReaderBase;

  static int OnError(TIFF*, void* self, const char* module, const char* format, va_list args) {
    char text[512];
    std::vsnprintf(text, sizeof text, format, args);
    auto* reader = static_cast<TiffRowReader*>(self);
    if (reader->error_.empty()) reader->error_ = std::string(module ? module : "libtiff") + ": " + text;
    return 1;
  }
  static int OnWarning(TIFF*, void*, const char*, const char*, va_list) { return 1; }

  // The file's samples of row `y`: in the strip buffer when reading by strips (as OpenCV reads
  // them: a strip decoded in one piece, so that a PackBits run across a row boundary decodes as
  // it does whole), else read as a scanline into `scanline`.
  StatusOr<const uint8_t*> RowSamples(int y, uint8_t* scanline) {
    error_.clear();
    if (strip_rows_ == 0) {
      if (TIFFReadScanline(tiff_, scanline, static_cast<uint32_t>(y), 0) < 0) return ReadError(y);
      return scanline;
    }
    const int strip = y / strip_rows_;
    if (strip != strip_) {
      const int rows_in_strip = std::min(strip_rows_, height_ - strip * strip_rows_);
      const tmsize_t want = static_cast<tmsize_t>(rows_in_strip) * static_cast<tmsize_t>(scanline_bytes_);
      if (TIFFReadEncodedStrip(tiff_, static_cast<uint32_t>(strip), strip_data_.data(), want) != want) {
        return ReadError(y);
      }
      strip_ = strip;
    }
    return strip_data_.data() + static_cast<size_t>(y - strip * strip_rows_) * scanline_bytes_;
  }
  Status ReadError(int y) {
    return DataError("TIFF data, row " + std::to_string(y) + ": " + (error_.empty() ? "cannot be read" : error_));
  }

  // Whether the file reads by rows; an error when its TIFF header is damaged. A file libtiff does
  // not open is left to the whole decode.
  StatusOr<bool> ReadHeader(const fs::path& path) {
    TIFFOpenOptions* open_options = TIFFOpenOptionsAlloc();
    if (!open_options) return Failed(name_ + ": libtiff could not allocate its options");
    TIFFOpenOptionsSetErrorHandlerExtR(open_options, &OnError, this);
    TIFFOpenOptionsSetWarningHandlerExtR(open_options, &OnWarning, this);
    // "m": read, not memory-map, the file: it stays open for the whole solve, and a mapped file
    // cut short meanwhile would be a SIGBUS instead of a read error.
    tiff_ = TIFFOpenExt(path.c_str(), "rm", open_options);
    TIFFOpenOptionsFree(open_options);
    if (!tiff_) return false;
    uint32_t width = 0, height = 0;
    uint16_t bits = 0, samples = 1, planar = PLANARCONFIG_CONTIG, photometric = 0, format = SAMPLEFORMAT_UINT;
    uint16_t orientation = ORIENTATION_TOPLEFT;
    if (!TIFFGetField(tiff_, TIFFTAG_IMAGEWIDTH, &width) || !TIFFGetField(tiff_, TIFFTAG_IMAGELENGTH, &height)) {
      return InvalidInput(name_ + ": cannot be decoded as tiff: no image width or length");
    }
    M23_RETURN_IF_ERROR(CheckClaimedSize(name_, width, height));
    TIFFGetFieldDefaulted(tiff_, TIFFTAG_BITSPERSAMPLE, &bits);
    TIFFGetFieldDefaulted(tiff_, TIFFTAG_SAMPLESPERPIXEL, &samples);
    TIFFGetFieldDefaulted(tiff_, TIFFTAG_PLANARCONFIG, &planar);
    TIFFGetFieldDefaulted(tiff_, TIFFTAG_SAMPLEFORMAT, &format);
    TIFFGetFieldDefaulted(tiff_, TIFFTAG_ORIENTATION, &orientation);
    if (!TIFFGetField(tiff_, TIFFTAG_PHOTOMETRIC, &photometric)) return false;
    const bool grey = photometric == PHOTOMETRIC_MINISBLACK && samples == 1;
    const bool rgb = photometric == PHOTOMETRIC_RGB && (samples == 3 || samples == 4);
    if (TIFFIsTiled(tiff_) || (planar != PLANARCONFIG_CONTIG && samples > 1) || (bits != 8 && bits != 16) ||
        format != SAMPLEFORMAT_UINT || orientation != ORIENTATION_TOPLEFT || !(grey || rgb) || width == 0 ||
        height == 0) {
      return false;
    }
    if (samples == 4) {
      // One extra sample after R, G, B. OpenCV reads 8-bit RGBA through TIFFReadRGBA, which
      // multiplies the colours by an alpha marked unassociated and refuses a file whose extra
      // samples leave fewer than three colours: such files are left to the whole decode. No tag
      // (what OpenCV writes), an unspecified or an associated alpha read the same here.
      uint16_t extras = 0;
      uint16_t* kinds = nullptr;
      if (TIFFGetField(tiff_, TIFFTAG_EXTRASAMPLES, &extras, &kinds) &&
          (extras != 1 || kinds == nullptr || kinds[0] == EXTRASAMPLE_UNASSALPHA)) {
        return false;
      }
    }
    samples_ = samples;
    scanline_bytes_ = static_cast<size_t>(width) * samples * (bits / 8);
    if (TIFFScanlineSize64(tiff_) != scanline_bytes_) return false;
    uint32_t rows_per_strip = 0;
    TIFFGetFieldDefaulted(tiff_, TIFFTAG_ROWSPERSTRIP, &rows_per_strip);
    const uint64_t strip_rows = std::min<uint64_t>(std::max<uint32_t>(rows_per_strip, 1), height);
    if (strip_rows * scanline_bytes_ <= kMaxStripBytes) {
      strip_rows_ = static_cast<int>(strip_rows);
      strip_data_.resize(strip_rows * scanline_bytes_);
    } else if (samples_ != (grey ? 1 : 3)) {
      scanline_.resize(scanline_bytes_);
    }
    SetUp(static_cast<int>(width), static_cast<int>(height), grey ? 1 : 3, bits);
    error_.clear();  // a complaint libtiff recovered from while opening is not a later error's cause
    return true;
  }

 private:
  // Strips up to this size are decoded whole into a buffer; larger ones (a file written as one
  // strip) by scanlines, which differ from the whole decode only for data the TIFF standard does
  // not allow (a PackBits run across rows).
  static constexpr uint64_t kMaxStripBytes = uint64_t{16} << 20;

  TIFF* tiff_ = nullptr;
  int samples_ = 1;
  size_t scanline_bytes_ = 0;
  int strip_rows_ = 0;  // > 0: read by strips into strip_data_
  int strip_ = -1;      // the strip held in strip_data_
  std::vector<uint8_t> strip_data_;
  std::vector<uint8_t> scanline_;  // RGBA rows, before the alpha is dropped
  std::string error_;
};

// A reader of type `Reader` for `path`, or nullptr when the file does not read by rows.
template <class Reader>
StatusOr<std::unique_ptr<RowImageReader>> OpenWith(const fs::path& path, const DecodeOptions& options) {
  M23_RETURN_IF_ERROR(CheckExists(path));
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return InvalidInput(path.string() + ": not a regular file");
  auto reader = std::make_unique<Reader>(path.string(), options);
  M23_ASSIGN_OR_RETURN(bool by_rows, reader->ReadHeader(path));
  if (!by_rows) return std::unique_ptr<RowImageReader>();
  return std::unique_ptr<RowImageReader>(std::move(reader));
}

}  // namespace

StatusOr<std::unique_ptr<RowImageReader>> OpenRowDecoder(const fs::path& path, const DecodeOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  const std::string ext = LowerExtension(path);
  if (ext == ".png") return OpenWith<PngRowReader>(path, options);
  if (ext == ".tif" || ext == ".tiff") return OpenWith<TiffRowReader>(path, options);
  return std::unique_ptr<RowImageReader>();
}

RowReaderOpener RowDecoderOpener(const DecodeOptions& options) {
  return [options](const fs::path& path) { return OpenRowDecoder(path, options); };
}

}  // namespace m23
