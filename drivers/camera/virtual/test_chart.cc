#include "drivers/camera/virtual/test_chart.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

namespace m23::vcam {

const std::array<cv::Vec3b, 8>& ChartBars() {
  static const std::array<cv::Vec3b, 8> kBars = {
      cv::Vec3b(255, 255, 255), cv::Vec3b(0, 255, 255), cv::Vec3b(255, 255, 0), cv::Vec3b(0, 255, 0),
      cv::Vec3b(255, 0, 255),   cv::Vec3b(0, 0, 255),   cv::Vec3b(255, 0, 0),   cv::Vec3b(0, 0, 0)};
  return kBars;
}

cv::Mat TestChart(int frame) {
  cv::Mat chart(kChartHeight, kChartWidth, CV_8UC3);
  const int bars_height = kChartHeight * 2 / 3;
  const int bar_width = kChartWidth / static_cast<int>(ChartBars().size());
  for (size_t b = 0; b < ChartBars().size(); ++b) {
    chart(cv::Rect(static_cast<int>(b) * bar_width, 0, bar_width, bars_height)).setTo(ChartBars()[b]);
  }
  constexpr int kSquare = 40;
  for (int y = bars_height; y < kChartHeight; y += kSquare) {
    for (int x = 0; x < kChartWidth; x += kSquare) {
      const bool white = ((x / kSquare) + ((y - bars_height) / kSquare)) % 2 == 0;
      chart(cv::Rect(x, y, std::min(kSquare, kChartWidth - x), std::min(kSquare, kChartHeight - y)))
          .setTo(white ? cv::Scalar(255, 255, 255) : cv::Scalar(0, 0, 0));
    }
  }
  // The frame number on a grey label in the board's middle.
  const cv::Rect label(kChartWidth / 2 - 120, bars_height + 50, 240, 60);
  chart(label).setTo(cv::Scalar(128, 128, 128));
  cv::putText(chart, "frame " + std::to_string(frame), {label.x + 12, label.y + 42}, cv::FONT_HERSHEY_SIMPLEX, 1.2,
              cv::Scalar(0, 0, 0), 2, cv::LINE_AA);
  return chart;
}

std::string TestChartJpeg(int frame) {
  std::vector<uchar> bytes;
  if (!cv::imencode(".jpg", TestChart(frame), bytes, {cv::IMWRITE_JPEG_QUALITY, 90})) return {};
  return std::string(bytes.begin(), bytes.end());
}

}  // namespace m23::vcam
