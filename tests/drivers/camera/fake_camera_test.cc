// The in-process fake, as the layers above will use it.
#include "drivers/camera/fake_camera.h"

#include <gtest/gtest.h>

#include "core/hash.h"
#include "drivers/camera/file_check.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {
namespace fs = std::filesystem;

TEST(FakeCamera, SettingsOfferedValuesAndRejection) {
  FakeCamera camera({});
  auto settings = camera.ListSettings();
  ASSERT_TRUE(settings.ok());
  ASSERT_EQ(settings->size(), LogicalSettingNames().size());
  for (size_t i = 0; i < settings->size(); ++i) EXPECT_EQ((*settings)[i].name, LogicalSettingNames()[i]);
  ASSERT_TRUE(camera.SetSetting("shutter", "1/125").ok());
  EXPECT_EQ(camera.GetSetting("shutter")->value, "1/125");
  const Status bad = camera.SetSetting("shutter", "1/100");
  EXPECT_EQ(bad.code(), StatusCode::kInvalidInput);
  EXPECT_NE(bad.message().find("1/250, 1/125"), std::string::npos) << bad.message();
  EXPECT_EQ(camera.GetSetting("shutter")->value, "1/125") << "never rounded to a neighbour";
}

TEST(FakeCamera, CaptureWritesVerifiedPair) {
  const fs::path dir = testing::MakeTempDir("fake");
  FakeCamera camera({});
  auto result = camera.Capture({dir, "a_", true, false, 2});
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  ASSERT_EQ(result->files.size(), 2u);
  for (const CapturedFile& f : result->files) {
    EXPECT_EQ(f.sha256, Sha256OfBytes(camera.last_shot().at(f.camera_name)));
    EXPECT_EQ(*Sha256OfFile(f.path), f.sha256);
  }
  ASSERT_TRUE(camera.SetSetting("image_format", "RAW").ok());
  auto raw_only = camera.Capture({dir, "", true, false, 1});
  ASSERT_TRUE(raw_only.ok());
  EXPECT_EQ(raw_only->files.size(), 1u);
  EXPECT_EQ(camera.capture_count(), 2);
}

TEST(FakeCamera, InjectedFaultsSurfaceInOrder) {
  const fs::path dir = testing::MakeTempDir("fake");
  FakeCamera camera({});
  camera.FailNext(Busy("fake busy"), 2);
  camera.FailNext(Timeout("fake timeout"));
  EXPECT_EQ(camera.Capture({dir}).status().code(), StatusCode::kBusy);
  EXPECT_EQ(camera.Capture({dir}).status().code(), StatusCode::kBusy);
  EXPECT_EQ(camera.Capture({dir}).status().code(), StatusCode::kTimeout);
  EXPECT_TRUE(camera.Capture({dir}).ok());
  camera.CorruptNext();
  auto corrupted = camera.Capture({dir});
  EXPECT_EQ(corrupted.status().code(), StatusCode::kDeviceError);
  EXPECT_EQ(corrupted.status().device_code(), kCorruptedDataCode);
}

TEST(FakeCamera, RenderCallbackMakesTheShot) {
  const fs::path dir = testing::MakeTempDir("fake");
  FakeCameraOptions options;
  std::vector<std::string> asked;
  options.render = [&](int shot, const std::string& name) -> StatusOr<std::string> {
    asked.push_back(std::to_string(shot) + " " + name);
    if (shot == 2) return Disconnected("rendered fault");
    return name.find(".JPG") != std::string::npos ? std::string("\xFF\xD8 jpeg \xFF\xD9") : std::string("II*\0 raw", 8);
  };
  FakeCamera camera(options);
  auto result = camera.Capture({dir});
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  ASSERT_EQ(result->files.size(), 2u);
  EXPECT_EQ(camera.last_shot().at("IMG_0001.JPG"), "\xFF\xD8 jpeg \xFF\xD9");
  EXPECT_EQ(camera.Capture({dir}).status().code(), StatusCode::kDisconnected);
  EXPECT_EQ(asked, (std::vector<std::string>{"1 IMG_0001.DNG", "1 IMG_0001.JPG", "2 IMG_0002.DNG"}));
}

TEST(FakeCamera, PreviewIsAJpegAndNoShot) {
  FakeCameraOptions options;
  options.generated_bytes = 100;
  FakeCamera camera(options);
  auto frame = camera.CapturePreview();
  ASSERT_TRUE(frame.ok()) << frame.status().ToString();
  ASSERT_EQ(frame->size(), 100u);
  EXPECT_EQ(frame->substr(0, 2), "\xFF\xD8");
  EXPECT_EQ(frame->substr(98), "\xFF\xD9");
  EXPECT_EQ(camera.preview_count(), 1);
  EXPECT_EQ(camera.capture_count(), 0);
  EXPECT_TRUE(camera.in_live_view());
  ASSERT_TRUE(camera.EndPreview().ok());
  EXPECT_FALSE(camera.in_live_view());
  camera.FailNext(Busy("live view busy"));
  EXPECT_EQ(camera.CapturePreview().status().code(), StatusCode::kBusy);
  // With a render callback the preview is its frame 0.
  std::vector<std::string> asked;
  options.render = [&](int shot, const std::string& name) -> StatusOr<std::string> {
    asked.push_back(std::to_string(shot) + " " + name);
    return std::string("\xFF\xD8 live \xFF\xD9");
  };
  FakeCamera rendered(options);
  EXPECT_EQ(*rendered.CapturePreview(), "\xFF\xD8 live \xFF\xD9");
  EXPECT_EQ(asked, (std::vector<std::string>{"0 preview.jpg"}));
}

TEST(FakeCamera, OptionsCheckNamesTheField) {
  CameraOptions options;
  EXPECT_TRUE(options.Check().ok());
  options.busy_backoff_max_ms = 1;
  EXPECT_NE(options.Check().message().find("camera.busy_backoff_max_ms"), std::string::npos);
  options = {};
  options.driver = "v4l2";
  EXPECT_NE(options.Check().message().find("camera.driver"), std::string::npos);
  FakeCameraOptions fake;
  fake.generated_bytes = 8;
  EXPECT_NE(fake.Check().message().find("fake_camera.generated_bytes"), std::string::npos);
  options = {};
  options.driver = "fake";
  auto camera = OpenCamera(options);
  ASSERT_TRUE(camera.ok());
  EXPECT_EQ((*camera)->info().model, FakeCameraOptions().model);
}

}  // namespace
}  // namespace m23
