// The virtual camera's test chart: what it shows when it has nothing else to show (a preview or a
// capture with an empty queue and no render command), like a body pointed at a chart on a bench.
// Plain C++ and OpenCV, private to the camlib and its tests.
#pragma once

#include <array>
#include <opencv2/core.hpp>
#include <string>

namespace m23::vcam {

constexpr int kChartWidth = 640;
constexpr int kChartHeight = 480;

/// The chart's eight colour bars, left to right over its top two thirds, in BGR: white, yellow,
/// cyan, green, magenta, red, blue, black (SMPTE order).
const std::array<cv::Vec3b, 8>& ChartBars();

/// The chart for frame `frame`: the bars, a checkerboard of 40-pixel squares below them (white
/// at the top-left square), and the frame number written on the board, so that successive
/// previews differ. BGR, kChartWidth x kChartHeight.
cv::Mat TestChart(int frame);

/// TestChart(frame) as a JPEG (quality 90); empty if the encoder fails.
std::string TestChartJpeg(int frame);

}  // namespace m23::vcam
