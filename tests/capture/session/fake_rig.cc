#include "tests/capture/session/fake_rig.h"

#include <chrono>
#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <thread>

#include "drivers/camera/camera.h"
#include "tests/testing/exif_jpeg.h"

namespace m23::testing {

FakeRig::FakeRig(FakeRigOptions options) : options_(std::move(options)), lights_(options_.channels) {
  FakeCameraOptions camera_options;
  camera_options.render = [this](int shot, const std::string& name) { return Render(shot, name); };
  camera_ = std::make_unique<FakeCamera>(camera_options);
}

StatusOr<std::string> FakeRig::Render(int shot, const std::string& name) {
  if (options_.capture_delay_ms > 0) std::this_thread::sleep_for(std::chrono::milliseconds(options_.capture_delay_ms));
  if (options_.stop_at_shot == shot && options_.stop != nullptr) options_.stop->store(true);
  if (auto it = options_.light_faults_at_shot.find(shot); it != options_.light_faults_at_shot.end()) {
    lights_.FailNext(it->second.first, it->second.second);
  }
  if (auto it = options_.failing_shots.find(shot); it != options_.failing_shots.end()) return it->second;
  if (name.size() < 4 || name.substr(name.size() - 4) != ".JPG") {
    return InvalidInput("the fake rig makes JPEG frames only (set image_format to Large Fine JPEG), asked for " + name);
  }
  // The light of this exposure: the one lit, or the one armed (its X-sync fires it now).
  int light = lights_.lit_channel();
  if (light < 0) light = lights_.armed_channel();
  lit_at_shot_.push_back(light);
  const auto shutter = camera_->GetSetting("shutter");
  shutter_at_shot_.push_back(shutter.ok() ? shutter->value : "?");
  int level = options_.ambient_level;
  if (light >= 0 && !options_.dead_channels.count(light) && !options_.dead_shots.count(shot)) {
    level = options_.saturating_channels.count(light) ? 255 : level + options_.lit_level + light;
  }
  cv::Mat image(options_.height_px, options_.width_px, CV_8UC3, cv::Scalar(level, level, level));
  // A gradient so that the frames are not flat (and percentiles mean something).
  for (int y = 0; y < image.rows; ++y)
    for (int x = 0; x < image.cols; ++x) {
      cv::Vec3b& p = image.at<cv::Vec3b>(y, x);
      const int v = std::min(255, level + (level < 255 ? x / 8 : 0));
      p = cv::Vec3b(v, v, v);
    }
  if (options_.exif_exposure) {
    const std::string shutter =
        options_.exif_fixed_shutter.empty() ? shutter_at_shot_.back() : options_.exif_fixed_shutter;
    M23_ASSIGN_OR_RETURN(const double seconds, ParseShutterSpeed(shutter));
    JpegExif exif;
    exif.exposure_time = seconds < 1 ? ExifRationalValue{1, static_cast<unsigned>(std::lround(1 / seconds))}
                                     : ExifRationalValue{static_cast<unsigned>(std::lround(seconds)), 1};
    return JpegWithExif(image, exif);
  }
  std::vector<uchar> bytes;
  if (!cv::imencode(".jpg", image, bytes, {cv::IMWRITE_JPEG_QUALITY, 95})) return IoError("fake rig: imencode failed");
  return std::string(bytes.begin(), bytes.end());
}

CapturePlan FakeRigPlan(int views, int lights) {
  CapturePlan plan;
  plan.views.clear();
  for (int v = 0; v < views; ++v) plan.views.push_back("view" + std::to_string(v));
  for (int c = 0; c < lights; ++c) {
    LightInfo light;
    light.channel = c;
    plan.lights.push_back(light);
  }
  plan.camera_settings = {{"image_format", "Large Fine JPEG"}, {"iso", "200"}};
  plan.retry_backoff_ms = 1;
  return plan;
}

}  // namespace m23::testing
