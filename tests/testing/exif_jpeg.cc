#include "tests/testing/exif_jpeg.h"

#include <libexif/exif-data.h>

#include <cstdlib>
#include <opencv2/imgcodecs.hpp>
#include <stdexcept>
#include <vector>

namespace m23::testing {

std::string JpegWithExif(const cv::Mat& image, const JpegExif& fields) {
  std::vector<uchar> jpeg;
  if (!cv::imencode(".jpg", image, jpeg, {cv::IMWRITE_JPEG_QUALITY, 100})) {
    throw std::runtime_error("JpegWithExif: imencode failed");
  }
  ExifData* exif = exif_data_new();
  exif_data_set_byte_order(exif, EXIF_BYTE_ORDER_INTEL);
  auto put_rational = [&](ExifTag tag, ExifRationalValue value) {
    if (value.den == 0) return;
    ExifEntry* e = exif_entry_new();
    exif_content_add_entry(exif->ifd[EXIF_IFD_EXIF], e);
    exif_entry_initialize(e, tag);
    if (!e->data) {  // tags libexif does not default: allocate one rational
      e->format = EXIF_FORMAT_RATIONAL;
      e->components = 1;
      e->size = 8;
      e->data = static_cast<unsigned char*>(calloc(1, 8));
    }
    exif_set_rational(e->data, EXIF_BYTE_ORDER_INTEL, {value.num, value.den});
    exif_entry_unref(e);
  };
  put_rational(EXIF_TAG_EXPOSURE_TIME, fields.exposure_time);
  put_rational(EXIF_TAG_FNUMBER, fields.f_number);
  put_rational(EXIF_TAG_FOCAL_LENGTH, fields.focal_length);
  if (fields.iso > 0) {
    ExifEntry* iso = exif_entry_new();
    exif_content_add_entry(exif->ifd[EXIF_IFD_EXIF], iso);
    exif_entry_initialize(iso, EXIF_TAG_ISO_SPEED_RATINGS);
    exif_set_short(iso->data, EXIF_BYTE_ORDER_INTEL, static_cast<ExifShort>(fields.iso));
    exif_entry_unref(iso);
  }
  unsigned char* blob = nullptr;
  unsigned int size = 0;
  exif_data_save_data(exif, &blob, &size);
  exif_data_unref(exif);
  if (blob == nullptr || size <= 6) {
    free(blob);
    throw std::runtime_error("JpegWithExif: libexif wrote no block");
  }
  std::string app1 = "\xFF\xE1";
  app1 += static_cast<char>((size + 2) >> 8);
  app1 += static_cast<char>((size + 2) & 0xFF);
  app1.append(reinterpret_cast<char*>(blob), size);
  free(blob);
  std::string bytes(jpeg.begin(), jpeg.end());
  bytes.insert(2, app1);
  return bytes;
}

}  // namespace m23::testing
