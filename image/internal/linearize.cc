#include "image/internal/linearize.h"

#include <cmath>

namespace m23::image_internal {

Linearizer::Linearizer(int bits, const DecodeOptions& options)
    : bits_(bits), identity_(bits == 16 && options.linear_16bit) {
  if (identity_) return;
  const int levels = bits == 8 ? 256 : 65536;
  const double gamma = options.gamma_8bit;
  table_.resize(levels);
  for (int i = 0; i < levels; ++i) {
    const double v = i / static_cast<double>(levels - 1);
    const double linear = gamma > 0 ? std::pow(v, gamma) : SrgbToLinear(v);
    table_[i] = static_cast<uint16_t>(std::lround(linear * 65535.0));
  }
}

void Linearizer::Apply(const cv::Mat& in, cv::Mat* out) const {
  if (identity_) {
    if (out->empty()) {
      *out = in;  // shares the pixels: nothing to convert
    } else if (out->data != in.data) {
      in.copyTo(*out);
    }
    return;
  }
  out->create(in.size(), CV_16UC(in.channels()));
  const int n = in.cols * in.channels();
  for (int y = 0; y < in.rows; ++y) {
    uint16_t* dst = out->ptr<uint16_t>(y);
    if (bits_ == 8) {
      const uint8_t* src = in.ptr<uint8_t>(y);
      for (int i = 0; i < n; ++i) dst[i] = table_[src[i]];
    } else {
      const uint16_t* src = in.ptr<uint16_t>(y);
      for (int i = 0; i < n; ++i) dst[i] = table_[src[i]];
    }
  }
}

}  // namespace m23::image_internal
