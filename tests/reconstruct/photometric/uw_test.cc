// The real UW photometric-stereo sets (../shared/data/psm-uw): 8-bit gamma-encoded TGA decoded
// through drivers/camera, lights.txt converted from y up / z toward the viewer.
#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "pipeline/ps_files.h"
#include "reconstruct/photometric/photometric_stereo.h"
#include "tests/reconstruct/photometric/decoder.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {
namespace fs = std::filesystem;

struct UwRun {
  PsResult result;
  cv::Mat mask;
};

// The UW images are decoded as linear (gamma 1): the grey sphere measures 3.9 degrees mean error
// that way and 17.3 with the inverse sRGB curve (normals far too slanted), although the data's
// README calls them gamma-encoded. GreySphereNormalsMatchASphere keeps both numbers honest.
DecodeOptions UwDecoding(bool srgb = false) {
  DecodeOptions options;
  options.gamma_8bit = srgb ? 0.0 : 1.0;
  return options;
}

UwRun RunSet(const fs::path& data, const std::string& name, const DecodeOptions& decode = UwDecoding()) {
  fs::path list_mask;
  auto files = ReadImageList((data / (name + ".txt")).string(), &list_mask);
  M23_CHECK(files.ok()) << files.status().ToString();
  auto lights = ReadLightFile(data / "lights.txt");
  M23_CHECK(lights.ok()) << lights.status().ToString();
  M23_CHECK(!list_mask.empty()) << name << ": the list has no mask";
  auto mask = ReadAnyMask(list_mask, testing::CameraDecoder());
  M23_CHECK(mask.ok()) << mask.status().ToString();
  auto stack = OpenImageFiles(*files, {}, testing::CameraDecoder(decode), testing::MakeTempDir("ps_uw"), 32);
  M23_CHECK(stack.ok()) << stack.status().ToString();
  auto result = RunPhotometricStereo(**stack, *lights, *mask, PsOptions());
  M23_CHECK(result.ok()) << result.status().ToString();
  return {*result, *mask};
}

TEST(PhotometricUw, EverySetGivesFiniteNormalsInsideItsMaskOnly) {
  M23_REQUIRE_SHARED_DATA(data, "psm-uw/lights.txt");
  for (const std::string name : {"buddha", "cat", "gray", "horse", "owl", "rock"}) {
    const UwRun run = RunSet(data.parent_path(), name);
    const cv::Mat& normals = run.result.normals.normals;
    int64_t outside = 0, non_finite = 0, not_unit = 0;
    for (int y = 0; y < normals.rows; ++y) {
      for (int x = 0; x < normals.cols; ++x) {
        const cv::Vec3f n = normals.at<cv::Vec3f>(y, x);
        const bool set = run.result.normals.mask.at<uint8_t>(y, x) != 0;
        if (!std::isfinite(n[0]) || !std::isfinite(n[1]) || !std::isfinite(n[2])) ++non_finite;
        if (set && run.mask.at<uint8_t>(y, x) == 0) ++outside;
        if (set && std::abs(cv::norm(n) - 1) > 1e-4) ++not_unit;
      }
    }
    const int64_t in_mask = cv::countNonZero(run.mask);
    std::printf("measured uw %s: %lld of %lld mask pixels solved, %.2f inliers of 12\n", name.c_str(),
                static_cast<long long>(run.result.pixels), static_cast<long long>(in_mask), run.result.mean_inliers);
    EXPECT_EQ(non_finite, 0) << name;
    EXPECT_EQ(outside, 0) << name;
    EXPECT_EQ(not_unit, 0) << name;
    EXPECT_EQ(run.result.pixels + run.result.rejected, in_mask) << name;
    EXPECT_GT(run.result.pixels, 0.9 * in_mask) << name;
  }
}

// The grey sphere: a circle fitted to its mask (centroid, radius from the area) gives analytic
// normals n = ((x - cx) / r, (y - cy) / r, -sqrt(1 - ...)) in our frame (orthographic), compared
// inside 0.9 r (the rim is where mask and fit disagree most). Measured: mean 3.88, median 3.32
// degrees decoded linear; 17.3 / 18.0 with the sRGB curve. The listed light directions are only
// good to 1-9 degrees (data README), hence the tolerance.
struct SphereError {
  double mean = 0, median = 0;
  size_t pixels = 0;
};

SphereError GreySphereError(const UwRun& run) {
  const cv::Moments moments = cv::moments(run.mask, /*binaryImage=*/true);
  const double cx = moments.m10 / moments.m00, cy = moments.m01 / moments.m00;
  const double radius = std::sqrt(moments.m00 / M_PI);
  std::vector<double> errors;
  for (int y = 0; y < run.mask.rows; ++y) {
    for (int x = 0; x < run.mask.cols; ++x) {
      if (!run.result.normals.mask.at<uint8_t>(y, x)) continue;
      const double u = (x - cx) / radius, v = (y - cy) / radius;
      if (u * u + v * v > 0.9 * 0.9) continue;
      const cv::Vec3f n = run.result.normals.normals.at<cv::Vec3f>(y, x);
      const double dot = n[0] * u + n[1] * v - n[2] * std::sqrt(1 - u * u - v * v);
      errors.push_back(std::acos(std::clamp(dot, -1.0, 1.0)) * 180 / M_PI);
    }
  }
  SphereError out;
  out.pixels = errors.size();
  if (errors.empty()) return out;
  for (double e : errors) out.mean += e;
  out.mean /= errors.size();
  std::nth_element(errors.begin(), errors.begin() + errors.size() / 2, errors.end());
  out.median = errors[errors.size() / 2];
  std::printf("measured uw gray sphere: centre (%.1f, %.1f) radius %.1f px, mean %.2f median %.2f deg over %zu px\n",
              cx, cy, radius, out.mean, out.median, out.pixels);
  return out;
}

TEST(PhotometricUw, GreySphereNormalsMatchASphere) {
  M23_REQUIRE_SHARED_DATA(data, "psm-uw/gray.txt");
  const SphereError linear = GreySphereError(RunSet(data.parent_path(), "gray"));
  ASSERT_GT(linear.pixels, 20000u);
  EXPECT_LT(linear.mean, 5.0);
  EXPECT_LT(linear.median, 4.5);
  const SphereError srgb = GreySphereError(RunSet(data.parent_path(), "gray", UwDecoding(/*srgb=*/true)));
  EXPECT_GT(srgb.mean, 2 * linear.mean);
}

}  // namespace
}  // namespace m23
