#include "image/decode.h"

#include <libexif/exif-data.h>
#include <libraw/libraw.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <fstream>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>

#include "core/file_names.h"
#include "core/file_util.h"
#include "core/image_io.h"
#include "image/internal/linearize.h"

namespace m23 {
namespace fs = std::filesystem;

namespace {

// Reads the EXIF block of a JPEG (or any file libexif understands) into `m`.
void ReadExif(const fs::path& path, FrameMetadata* m) {
  std::unique_ptr<ExifData, decltype(&exif_data_unref)> data(exif_data_new_from_file(path.c_str()), &exif_data_unref);
  if (!data) return;
  const ExifByteOrder order = exif_data_get_byte_order(data.get());
  auto rational = [&](ExifTag tag) -> double {
    ExifEntry* e = exif_data_get_entry(data.get(), tag);
    if (!e || e->format != EXIF_FORMAT_RATIONAL || e->components < 1) return 0;
    const ExifRational r = exif_get_rational(e->data, order);
    return r.denominator ? static_cast<double>(r.numerator) / r.denominator : 0;
  };
  auto text = [&](ExifTag tag) -> std::string {
    ExifEntry* e = exif_data_get_entry(data.get(), tag);
    if (!e || e->format != EXIF_FORMAT_ASCII || !e->data) return {};
    return std::string(reinterpret_cast<const char*>(e->data),
                       strnlen(reinterpret_cast<const char*>(e->data), e->size));
  };
  m->exposure_s = rational(EXIF_TAG_EXPOSURE_TIME);
  m->aperture_f = rational(EXIF_TAG_FNUMBER);
  m->focal_length_mm = rational(EXIF_TAG_FOCAL_LENGTH);
  if (ExifEntry* e = exif_data_get_entry(data.get(), EXIF_TAG_ISO_SPEED_RATINGS); e && e->format == EXIF_FORMAT_SHORT) {
    m->iso = exif_get_short(e->data, order);
  }
  m->make = text(EXIF_TAG_MAKE);
  m->model = text(EXIF_TAG_MODEL);
}

// A small TGA reader (OpenCV has none): uncompressed or RLE, 8-bit grey, 24- or 32-bit colour.
StatusOr<cv::Mat> ReadTga(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::vector<unsigned char> b((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string name = path.string();
  if (b.size() < 18) return InvalidInput(name + ": too short for a TGA header");
  const int id_length = b[0], color_map = b[1], type = b[2];
  const int width = b[12] | (b[13] << 8), height = b[14] | (b[15] << 8), bits = b[16], descriptor = b[17];
  if (color_map != 0 || (type != 2 && type != 3 && type != 10 && type != 11)) {
    return InvalidInput(name + ": TGA image type " + std::to_string(type) + " (colour-mapped?) is not supported");
  }
  const int channels = bits / 8;
  if (!((type == 3 || type == 11) ? bits == 8 : (bits == 24 || bits == 32)) || width <= 0 || height <= 0) {
    return InvalidInput(name + ": TGA with " + std::to_string(bits) + " bits per pixel is not supported");
  }
  const size_t n = static_cast<size_t>(width) * height * channels;
  size_t pos = 18 + id_length;
  // The same bound on the header's claim as OpenCV's readers, and no more pixels than the data
  // can hold (an RLE packet of 1 + channels bytes makes at most 128 pixels).
  if (static_cast<size_t>(width) * height > (size_t{1} << 30)) {
    return InvalidInput(name + ": the TGA header claims " + std::to_string(width) + " x " + std::to_string(height) +
                        " pixels (more than 2^30)");
  }
  if (pos > b.size() || n / channels > (b.size() - pos) * 128) return InvalidInput(name + ": TGA pixel data truncated");
  std::vector<unsigned char> pixels;
  pixels.reserve(n);
  if (type == 2 || type == 3) {
    if (b.size() < pos + n) return InvalidInput(name + ": TGA pixel data truncated");
    pixels.assign(b.begin() + static_cast<long>(pos), b.begin() + static_cast<long>(pos + n));
  } else {
    while (pixels.size() < n) {
      if (pos >= b.size()) return InvalidInput(name + ": TGA RLE data truncated");
      const int header = b[pos++];
      const int count = (header & 0x7F) + 1;
      if (header & 0x80) {
        if (pos + channels > b.size()) return InvalidInput(name + ": TGA RLE data truncated");
        for (int i = 0; i < count; ++i)
          pixels.insert(pixels.end(), b.begin() + static_cast<long>(pos),
                        b.begin() + static_cast<long>(pos + channels));
        pos += channels;
      } else {
        const size_t bytes = static_cast<size_t>(count) * channels;
        if (pos + bytes > b.size()) return InvalidInput(name + ": TGA RLE data truncated");
        pixels.insert(pixels.end(), b.begin() + static_cast<long>(pos), b.begin() + static_cast<long>(pos + bytes));
        pos += bytes;
      }
    }
    pixels.resize(n);
  }
  cv::Mat image(height, width, CV_8UC(channels), pixels.data());
  image = image.clone();                                // TGA stores B, G, R(, A) like OpenCV
  if (!(descriptor & 0x20)) cv::flip(image, image, 0);  // origin at the bottom left
  if (descriptor & 0x10) cv::flip(image, image, 1);     // origin at the right
  if (channels == 4) cv::cvtColor(image, image, cv::COLOR_BGRA2BGR);
  return image;
}

}  // namespace

double SrgbToLinear(double v) {
  return v <= 0.04045 ? v / 12.92 : std::pow((v + 0.055) / 1.055, 2.4);
}

bool IsRawFile(const fs::path& path) {
  return HasRawExtension(path);
}

Status DecodeOptions::Check() const {
  if (white_balance.size() != 4) {
    return InvalidInput("decode.white_balance: expected 4 multipliers (R, G, B, G2), got " +
                        std::to_string(white_balance.size()));
  }
  for (double w : white_balance)
    if (!(w > 0) || !std::isfinite(w)) return InvalidInput("decode.white_balance: multipliers must be > 0");
  if (raw_color != "raw" && raw_color != "srgb") {
    return InvalidInput("decode.raw_color: expected \"raw\" or \"srgb\", got \"" + raw_color + "\"");
  }
  if (gamma_8bit < 0 || !std::isfinite(gamma_8bit)) {
    return InvalidInput("decode.gamma_8bit: expected 0 (sRGB) or a gamma > 0, got " + std::to_string(gamma_8bit));
  }
  return Status::Ok();
}

void ReadDecodeOptions(ConfigSection s, DecodeOptions* o) {
  s.Read("white_balance", &o->white_balance);
  s.Read("half_size", &o->half_size);
  s.Read("raw_color", &o->raw_color);
  s.Read("gamma_8bit", &o->gamma_8bit);
  s.Read("linear_16bit", &o->linear_16bit);
}

StatusOr<DecodedImage> DecodeRaw(const fs::path& path, const DecodeOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  const std::string name = path.string();
  auto raw = std::make_unique<LibRaw>(LIBRAW_OPIONS_NO_DATAERR_CALLBACK);  // large: keep off the stack
  auto fail = [&](const char* step, int code) {
    return InvalidInput(name + ": LibRaw " + step + ": " + libraw_strerror(code));
  };
  if (int r = raw->open_file(path.c_str()); r != LIBRAW_SUCCESS) return fail("open", r);
  if (int r = raw->unpack(); r != LIBRAW_SUCCESS) return fail("unpack", r);
  libraw_output_params_t& p = raw->imgdata.params;
  p.output_bps = 16;
  p.gamm[0] = 1.0;  // linear: gamma 1, no toe
  p.gamm[1] = 1.0;
  p.no_auto_bright = 1;
  p.use_camera_wb = 0;
  p.use_auto_wb = 0;
  for (int c = 0; c < 4; ++c) p.user_mul[c] = static_cast<float>(options.white_balance[c]);
  p.half_size = options.half_size ? 1 : 0;
  p.output_color = options.raw_color == "raw" ? 0 : 1;
  p.highlight = 0;  // clip
  p.user_flip = 0;  // keep the sensor's orientation: pixels stay where the rig's calibration put them

  p.adjust_maximum_thr = 0.0f;  // keep the file's white level, not the image's brightest pixel

  // Black level per channel: global + per-channel + the mean of a repeat pattern. LibRaw moves
  // only the black common to all four channel slots into `black` (the one it subtracts from the
  // white level), and a 3-colour image leaves slot 3 at 0; so we hand it the levels explicitly:
  // the smallest channel black as the common part, the rest per channel.
  const libraw_colordata_t& color = raw->imgdata.color;
  const int colors = std::max(1, std::min(4, raw->imgdata.idata.colors));
  double pattern = 0;
  if (color.cblack[4] > 0 && color.cblack[5] > 0) {  // a black pattern (e.g. DNG BlackLevelRepeatDim)
    const int cells = static_cast<int>(color.cblack[4] * color.cblack[5]);
    for (int i = 0; i < cells && 6 + i < LIBRAW_CBLACK_SIZE; ++i) pattern += color.cblack[6 + i];
    pattern /= cells;
  }
  double channel_black[4];
  for (int c = 0; c < 4; ++c) {
    const int from = (c < colors) ? c : 1;  // the second green of a 3-colour image is green
    channel_black[c] = color.black + color.cblack[from] + pattern;
  }
  const double common = *std::min_element(channel_black, channel_black + colors);
  p.user_black = static_cast<int>(std::lround(common));
  for (int c = 0; c < 4; ++c) p.user_cblack[c] = static_cast<int>(std::lround(channel_black[c] - common));
  double black = 0;
  for (int c = 0; c < colors; ++c) black += channel_black[c];
  black /= colors;
  DecodedImage out;
  FrameMetadata& m = out.metadata;
  m.black_level = black;
  m.white_level = color.maximum;
  m.source_bits = static_cast<int>(std::ceil(std::log2(std::max<double>(2, color.maximum + 1))));

  if (int r = raw->dcraw_process(); r != LIBRAW_SUCCESS) return fail("process", r);
  int error = 0;
  libraw_processed_image_t* image = raw->dcraw_make_mem_image(&error);
  if (!image) return fail("make image", error);
  std::unique_ptr<libraw_processed_image_t, void (*)(libraw_processed_image_t*)> owned(
      image, [](libraw_processed_image_t* i) { LibRaw::dcraw_clear_mem(i); });
  if (image->type != LIBRAW_IMAGE_BITMAP || image->bits != 16 || (image->colors != 3 && image->colors != 1)) {
    return InvalidInput(name + ": LibRaw produced an unexpected image (" + std::to_string(image->colors) +
                        " colours, " + std::to_string(image->bits) + " bits)");
  }
  cv::Mat rgb(image->height, image->width, CV_16UC(image->colors), image->data);
  if (image->colors == 3) {
    cv::cvtColor(rgb, out.image, cv::COLOR_RGB2BGR);
  } else {
    out.image = rgb.clone();
  }
  const libraw_imgother_t& other = raw->imgdata.other;
  m.exposure_s = other.shutter;
  m.iso = other.iso_speed;
  m.aperture_f = other.aperture;
  m.focal_length_mm = other.focal_len;
  m.make = raw->imgdata.idata.make;
  m.model = raw->imgdata.idata.model;
  m.format = "raw";
  m.saturation_level = 65535;
  m.half_size = options.half_size;
  return out;
}

StatusOr<DecodedImage> DecodeImage(const fs::path& path, const DecodeOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  M23_RETURN_IF_ERROR(CheckExists(path));
  if (IsRawFile(path)) return DecodeRaw(path, options);
  const std::string ext = LowerExtension(path);
  DecodedImage out;
  FrameMetadata& m = out.metadata;
  cv::Mat image;
  if (ext == ".tga") {
    M23_ASSIGN_OR_RETURN(image, ReadTga(path));
    m.format = "tga";
  } else if (ext == ".jpg" || ext == ".jpeg" || ext == ".png" || ext == ".tif" || ext == ".tiff") {
    M23_ASSIGN_OR_RETURN(image, ReadImageFile(path, cv::IMREAD_UNCHANGED));
    m.format = ext == ".jpg" || ext == ".jpeg" ? "jpeg" : ext == ".png" ? "png" : "tiff";
  } else {
    return InvalidInput(path.string() + ": unsupported image type '" + ext +
                        "' (expected a RAW, .jpg, .png, .tif or .tga)");
  }
  if (image.empty()) return InvalidInput(path.string() + ": cannot be decoded as " + m.format);
  if (image.channels() == 4) cv::cvtColor(image, image, cv::COLOR_BGRA2BGR);
  if (image.channels() == 2) cv::cvtColor(image, image, cv::COLOR_GRAY2BGR);  // never produced by imread
  if (m.format == "jpeg") ReadExif(path, &m);
  if (image.depth() != CV_8U && image.depth() != CV_16U) {
    return InvalidInput(path.string() + ": only 8- and 16-bit integer images are supported");
  }
  m.source_bits = image.depth() == CV_8U ? 8 : 16;
  m.white_level = image.depth() == CV_8U ? 255 : 65535;
  image_internal::Linearizer(m.source_bits, options).Apply(image, &out.image);
  m.saturation_level = 65535;
  return out;
}

}  // namespace m23
