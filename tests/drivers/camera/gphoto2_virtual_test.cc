// The real libgphoto2 driver against the virtual camlib (drivers/camera/virtual/), loaded by the
// real libgphoto2 through CAMLIBS. HOME points at a temporary directory so that a user's
// ~/.gphoto settings cannot leak in.
#include <fcntl.h>
#include <gphoto2/gphoto2.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <fstream>
#include <map>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <set>
#include <sstream>

#include "capture/camera_command.h"
#include "core/file_util.h"
#include "core/hash.h"
#include "core/json.h"
#include "drivers/camera/camera.h"
#include "drivers/camera/file_check.h"
#include "drivers/camera/internal/gphoto2_util.h"
#include "drivers/camera/internal/usb_reset.h"
#include "drivers/camera/virtual/test_chart.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr const char* kModel = "merge23d Virtual DSLR";

double MsSince(Clock::time_point t) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t).count();
}

class VirtualCameraTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    static const fs::path home = testing::MakeTempDir("gphoto_home");
    setenv("HOME", home.c_str(), 1);
  }

  void SetUp() override {
    root_ = testing::MakeTempDir("vcam");
    fs::create_directories(root_ / "queue");
    options_.camlibs_dir = M23_VCAM_CAMLIBS_DIR;
    options_.model = kModel;
    options_.port = "disk:" + root_.string();
    options_.busy_backoff_ms = 5;
    options_.event_timeout_ms = 2000;
    out_ = root_ / "out";
  }

  // Queues one exposure (a DNG-like and a JPEG-like file) and returns sha256 by extension.
  std::map<std::string, std::string> QueueShot(int index, int bytes = 3000) {
    std::mt19937 rng(static_cast<uint32_t>(index));
    auto random = [&](int n) {
      std::string s(static_cast<size_t>(n), '\0');
      for (char& c : s) c = static_cast<char>(rng());
      return s;
    };
    char stem[16];
    std::snprintf(stem, sizeof stem, "%05d", index);
    const std::string raw = std::string("II*\0", 4) + random(bytes);
    const std::string jpeg = "\xFF\xD8" + random(bytes / 3) + "\xFF\xD9";
    EXPECT_TRUE(WriteFileAtomic(root_ / "queue" / (std::string(stem) + ".dng"), raw).ok());
    EXPECT_TRUE(WriteFileAtomic(root_ / "queue" / (std::string(stem) + ".jpg"), jpeg).ok());
    return {{".DNG", Sha256OfBytes(raw)}, {".JPG", Sha256OfBytes(jpeg)}};
  }

  // Lines of the camera's operation log equal to `line`.
  int LogCount(const std::string& line) const {
    std::ifstream in(root_ / "log");
    int n = 0;
    for (std::string l; std::getline(in, l);) n += l == line;
    return n;
  }

  void Control(const std::string& text) { ASSERT_TRUE(WriteFileAtomic(root_ / "control", text).ok()); }

  std::unique_ptr<Camera> Open() {
    auto camera = OpenCamera(options_);
    EXPECT_TRUE(camera.ok()) << camera.status().ToString();
    return camera.ok() ? std::move(camera).value() : nullptr;
  }

  size_t CardFiles() const {
    return static_cast<size_t>(std::distance(fs::directory_iterator(root_ / "card"), fs::directory_iterator()));
  }

  fs::path root_, out_;
  CameraOptions options_;
};

TEST_F(VirtualCameraTest, DetectsThroughExtraPort) {
  CameraOptions options = options_;
  options.model.clear();
  options.port.clear();
  options.extra_ports = {"disk:" + root_.string()};
  auto found = DetectCameras(options);
  ASSERT_TRUE(found.ok()) << found.status().ToString();
  ASSERT_EQ(found->size(), 1u);
  EXPECT_EQ((*found)[0].model, kModel);
  EXPECT_EQ((*found)[0].port, "disk:" + root_.string());
  auto camera = OpenCamera(options);  // first found
  ASSERT_TRUE(camera.ok()) << camera.status().ToString();
  EXPECT_EQ((*camera)->info().model, kModel);
}

TEST_F(VirtualCameraTest, GetAndSetEveryLogicalSetting) {
  auto camera = Open();
  ASSERT_TRUE(camera);
  auto settings = camera->ListSettings();
  ASSERT_TRUE(settings.ok()) << settings.status().ToString();
  ASSERT_EQ(settings->size(), LogicalSettingNames().size());
  std::map<std::string, std::string> targets;
  for (const SettingInfo& s : *settings) {
    ASSERT_GE(s.choices.size(), 2u) << s.name;
    // Pick an offered value other than the current one, set it, read it back.
    const std::string target = s.choices.front() == s.value ? s.choices.back() : s.choices.front();
    targets[s.name] = target;
    ASSERT_TRUE(camera->SetSetting(s.name, target).ok()) << s.name;
    auto back = camera->GetSetting(s.name);
    ASSERT_TRUE(back.ok());
    EXPECT_EQ(back->value, target) << s.name;
  }
  // The settings persist across re-opening, as on a real body.
  camera.reset();
  camera = Open();
  for (const auto& [name, target] : targets) EXPECT_EQ(camera->GetSetting(name)->value, target) << name;
}

TEST_F(VirtualCameraTest, ValueNotOfferedIsInvalidInputListingChoices) {
  auto camera = Open();
  ASSERT_TRUE(camera);
  ASSERT_TRUE(camera->SetSetting("iso", "400").ok());
  const Status s = camera->SetSetting("iso", "12345");
  EXPECT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_NE(s.message().find("does not offer '12345'"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("100, 200, 400"), std::string::npos) << s.message();
  EXPECT_EQ(camera->GetSetting("iso")->value, "400");  // unchanged, not rounded
  EXPECT_EQ(camera->GetSetting("focus_distance").status().code(), StatusCode::kNotFound);
}

TEST_F(VirtualCameraTest, NikonWidgetNamesMapToLogicalNames) {
  ASSERT_TRUE(WriteFileAtomic(root_ / "camera.conf", "vendor nikon\n").ok());
  auto camera = Open();
  ASSERT_TRUE(camera);
  auto aperture = camera->GetSetting("aperture");
  ASSERT_TRUE(aperture.ok());
  EXPECT_EQ(aperture->widget, "f-number");
  auto format = camera->GetSetting("image_format");
  ASSERT_TRUE(format.ok());
  EXPECT_EQ(format->widget, "imagequality");
  EXPECT_TRUE(camera->SetSetting("aperture", "5.6").ok());
  EXPECT_EQ(camera->GetSetting("aperture")->value, "5.6");
}

TEST_F(VirtualCameraTest, CaptureDownloadsVerifiedRawJpegPair) {
  auto camera = Open();
  ASSERT_TRUE(camera);
  const auto sums = QueueShot(1);
  CaptureRequest request{out_, "v0_", true, false, 2};
  auto result = camera->Capture(request);
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  ASSERT_EQ(result->files.size(), 2u);
  EXPECT_EQ(result->files[0].camera_name, "IMG_0001.DNG");  // RAW first
  EXPECT_EQ(result->files[1].camera_name, "IMG_0001.JPG");
  for (const CapturedFile& f : result->files) {
    EXPECT_EQ(f.path.filename().string(), "v0_" + f.camera_name);
    EXPECT_EQ(f.sha256, sums.at(f.path.extension().string()));
    EXPECT_EQ(*Sha256OfFile(f.path), f.sha256);
    EXPECT_EQ(f.size_bytes, fs::file_size(f.path));
  }
  EXPECT_EQ(CardFiles(), 0u) << "files are deleted on the camera after download";
  EXPECT_EQ(std::distance(fs::directory_iterator(out_), fs::directory_iterator()), 2) << "no temporaries left";
}

TEST_F(VirtualCameraTest, JpegOnlyFormatGivesOneFileAndKeepOnCamera) {
  auto camera = Open();
  ASSERT_TRUE(camera);
  ASSERT_TRUE(camera->SetSetting("image_format", "Large Fine JPEG").ok());
  const auto sums = QueueShot(1);
  auto result = camera->Capture({out_, "", false, false, 0});
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  ASSERT_EQ(result->files.size(), 1u);
  EXPECT_EQ(result->files[0].sha256, sums.at(".JPG"));
  EXPECT_EQ(CardFiles(), 1u);
}

TEST_F(VirtualCameraTest, TriggerThenFileAddedEvents) {
  auto camera = Open();
  ASSERT_TRUE(camera);
  const auto sums = QueueShot(7);
  auto result = camera->Capture({out_, "", true, true, 2});
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  ASSERT_EQ(result->files.size(), 2u);
  for (const CapturedFile& f : result->files) EXPECT_EQ(f.sha256, sums.at(f.path.extension().string()));
}

TEST_F(VirtualCameraTest, TwoHundredCapturesNoneLostOrDuplicated) {
  constexpr int kShots = 200;
  std::map<std::string, int> expected;  // sha256 -> count
  for (int i = 0; i < kShots; ++i)
    for (const auto& [ext, sum] : QueueShot(i, 2000)) ++expected[sum];
  auto camera = Open();
  ASSERT_TRUE(camera);
  std::set<fs::path> paths;
  std::map<std::string, int> got;
  const auto start = Clock::now();
  for (int i = 0; i < kShots; ++i) {
    auto result = camera->Capture({out_, "", true, false, 2});
    ASSERT_TRUE(result.ok()) << "capture " << i << ": " << result.status().ToString();
    ASSERT_EQ(result->files.size(), 2u);
    for (const CapturedFile& f : result->files) {
      EXPECT_TRUE(paths.insert(f.path).second) << "duplicate " << f.path;
      ++got[f.sha256];
    }
  }
  const double mean_ms = MsSince(start) / kShots;
  EXPECT_EQ(got, expected) << "every checksum exactly once";
  EXPECT_EQ(paths.size(), 2u * kShots);
  EXPECT_EQ(CardFiles(), 0u);
  EXPECT_LT(mean_ms, 100.0) << "a cycle against the virtual camera must stay well under 100 ms";

  // What our driver adds: the same cycle through bare libgphoto2 calls (no deadline, retry,
  // verification, rename), interleaved one for one with the driver's so that the load of a shared
  // machine affects both alike; medians of 100 pairs.
  constexpr int kPairs = 100;
  for (int i = 0; i < 2 * kPairs; ++i) QueueShot(1000 + i, 2000);
  GPContext* context = gp_context_new();
  CameraAbilitiesList* abilities;
  gp_abilities_list_new(&abilities);
  gp_abilities_list_load(abilities, context);
  CameraAbilities a;
  gp_abilities_list_get_abilities(abilities, gp_abilities_list_lookup_model(abilities, kModel), &a);
  GPPortInfoList* ports;
  gp_port_info_list_new(&ports);
  gp_port_info_list_load(ports);
  GPPortInfo port;
  gp_port_info_list_get_info(ports, gp_port_info_list_lookup_path(ports, options_.port.c_str()), &port);
  ::Camera* raw;
  gp_camera_new(&raw);
  gp_camera_set_abilities(raw, a);
  gp_camera_set_port_info(raw, port);
  ASSERT_EQ(gp_camera_init(raw, context), GP_OK);
  const fs::path bare = root_ / "bare";
  fs::create_directories(bare);
  auto bare_cycle = [&] {
    CameraFilePath path;
    if (gp_camera_capture(raw, GP_CAPTURE_IMAGE, &path, context) < GP_OK) return false;
    std::vector<CameraFilePath> files = {path};
    for (;;) {
      CameraEventType type;
      void* data = nullptr;
      if (gp_camera_wait_for_event(raw, 1000, &type, &data, context) < GP_OK) return false;
      if (type == GP_EVENT_FILE_ADDED) files.push_back(*static_cast<CameraFilePath*>(data));
      std::free(data);
      if (type == GP_EVENT_CAPTURE_COMPLETE || type == GP_EVENT_TIMEOUT) break;
    }
    for (const CameraFilePath& f : files) {
      CameraFile* file;
      gp_file_new_from_fd(&file, ::open((bare / f.name).c_str(), O_CREAT | O_WRONLY | O_TRUNC, 0644));
      const int r = gp_camera_file_get(raw, f.folder, f.name, GP_FILE_TYPE_NORMAL, file, context);
      gp_file_unref(file);
      if (r < GP_OK || gp_camera_file_delete(raw, f.folder, f.name, context) < GP_OK) return false;
    }
    return files.size() == 2;
  };
  std::vector<double> driver_ms, bare_ms, added_ms;
  for (int i = 0; i < kPairs; ++i) {
    auto t = Clock::now();
    ASSERT_TRUE(camera->Capture({out_, "", true, false, 2}).ok());
    driver_ms.push_back(MsSince(t));
    t = Clock::now();
    ASSERT_TRUE(bare_cycle());
    bare_ms.push_back(MsSince(t));
    added_ms.push_back(driver_ms.back() - bare_ms.back());
  }
  gp_camera_exit(raw, context);
  gp_camera_unref(raw);
  gp_port_info_list_free(ports);
  gp_abilities_list_free(abilities);
  gp_context_unref(context);
  auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
    return v[v.size() / 2];
  };
  std::printf(
      "[ measured ] capture+download cycle (RAW+JPEG, 2 x ~2 KB), medians of %d interleaved pairs: driver %.2f ms, "
      "bare libgphoto2 %.2f ms, driver adds %.2f ms (200-capture run: mean %.2f ms per cycle)\n",
      kPairs, median(driver_ms), median(bare_ms), median(added_ms), mean_ms);
}

TEST_F(VirtualCameraTest, BusyIsRetriedToSuccess) {
  auto camera = Open();
  ASSERT_TRUE(camera);
  const auto sums = QueueShot(1);
  Control("busy 3\n");
  auto result = camera->Capture({out_, "", true, false, 2});
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  EXPECT_EQ(result->busy_retries, 3);
  EXPECT_EQ(result->files[0].sha256, sums.at(".DNG"));
}

TEST_F(VirtualCameraTest, BusyBeyondRetriesIsReportedBusy) {
  options_.busy_retries = 2;
  auto camera = Open();
  ASSERT_TRUE(camera);
  QueueShot(1);
  Control("busy 10\n");
  auto result = camera->Capture({out_, "", true, false, 2});
  EXPECT_EQ(result.status().code(), StatusCode::kBusy) << result.status().ToString();
}

TEST_F(VirtualCameraTest, TimeoutReportedWithinDeadline) {
  options_.capture_timeout_ms = 400;
  auto camera = Open();
  ASSERT_TRUE(camera);
  QueueShot(1);
  Control("timeout 1\n");  // the body hangs until cancelled
  const auto start = Clock::now();
  auto result = camera->Capture({out_, "", true, false, 2});
  const double elapsed = MsSince(start);
  EXPECT_EQ(result.status().code(), StatusCode::kTimeout) << result.status().ToString();
  std::printf("[ measured ] timeout reported after %.1f ms (deadline 400 ms)\n", elapsed);
  EXPECT_GE(elapsed, 400.0);
  EXPECT_LE(elapsed, 400.0 + 250.0) << "reported within the deadline plus 250 ms";
  // The camera answers again afterwards.
  auto next = camera->Capture({out_, "", true, false, 2});
  EXPECT_TRUE(next.ok()) << next.status().ToString();
}

TEST_F(VirtualCameraTest, CameraOwnTimeoutIsReportedAsTimeout) {
  auto camera = Open();
  ASSERT_TRUE(camera);
  QueueShot(1);
  Control("timeout 1 100\n");  // the body gives up by itself after 100 ms
  const auto start = Clock::now();
  auto result = camera->Capture({out_, "", true, false, 2});
  const double elapsed = MsSince(start);
  EXPECT_EQ(result.status().code(), StatusCode::kTimeout) << result.status().ToString();
  EXPECT_GE(elapsed, 100.0);
  EXPECT_LE(elapsed, 100.0 + 250.0);
}

TEST_F(VirtualCameraTest, DisconnectRecoveredByReinit) {
  auto camera = Open();
  ASSERT_TRUE(camera);
  const auto sums = QueueShot(1);
  Control("disconnect 1\n");
  auto result = camera->Capture({out_, "", true, false, 2});
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  EXPECT_EQ(result->reinits, 1);
  EXPECT_EQ(result->files[1].sha256, sums.at(".JPG"));
}

TEST_F(VirtualCameraTest, IoErrorRecoveredByReinit) {
  auto camera = Open();
  ASSERT_TRUE(camera);
  QueueShot(1);
  Control("io_error 1\n");
  auto result = camera->Capture({out_, "", true, false, 2});
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  EXPECT_EQ(result->reinits, 1);
}

TEST_F(VirtualCameraTest, PermanentDisconnectGivesUpClearly) {
  options_.reinit_attempts = 2;
  auto camera = Open();
  ASSERT_TRUE(camera);
  QueueShot(1);
  Control("disconnect 1\ninit_fail 10\n");
  auto result = camera->Capture({out_, "", true, false, 2});
  ASSERT_EQ(result.status().code(), StatusCode::kDisconnected) << result.status().ToString();
  const std::string& m = result.status().message();
  EXPECT_NE(m.find("giving up"), std::string::npos) << m;
  EXPECT_NE(m.find("2 re-initialisations"), std::string::npos) << m;
  EXPECT_NE(m.find("not a USB port"), std::string::npos) << m;
}

TEST_F(VirtualCameraTest, TruncatedDownloadIsFetchedAgain) {
  auto camera = Open();
  ASSERT_TRUE(camera);
  const auto sums = QueueShot(1);
  Control("corrupt 1\n");
  auto result = camera->Capture({out_, "", true, false, 2});
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  EXPECT_EQ(result->files[0].sha256, sums.at(".DNG"));
}

TEST_F(VirtualCameraTest, CorruptedFileDetected) {
  for (const char* fault : {"corrupt 2\n", "garble 2\n"}) {
    auto camera = Open();
    ASSERT_TRUE(camera);
    QueueShot(1);
    Control(fault);
    auto result = camera->Capture({out_, "", true, false, 2});
    EXPECT_EQ(result.status().code(), StatusCode::kDeviceError) << fault << result.status().ToString();
    EXPECT_EQ(result.status().device_code(), kCorruptedDataCode);
    EXPECT_NE(result.status().message().find("corrupted"), std::string::npos);
    EXPECT_FALSE(fs::exists(out_ / "IMG_0001.DNG")) << "no corrupted file under its final name";
    fs::remove_all(root_ / "card");
    fs::remove(root_ / "counter");
  }
}

TEST_F(VirtualCameraTest, UsbClaimErrorIsExplained) {
  Control("claim 1\n");
  auto camera = OpenCamera(options_);
  ASSERT_FALSE(camera.ok());
  EXPECT_EQ(camera.status().code(), StatusCode::kDeviceError);
  EXPECT_EQ(camera.status().device_code(), -53);
  EXPECT_NE(camera.status().message().find("file manager"), std::string::npos) << camera.status().message();
  EXPECT_NE(camera.status().message().find("gvfs"), std::string::npos);
}

// Decodes `jpeg` and checks it is the test chart: its size, each colour bar at its centre and the
// checkerboard's first two squares. JPEG at quality 90 keeps flat regions within a few counts;
// the tolerance is 16 of 255 on every channel.
void ExpectTestChart(const std::string& jpeg) {
  const std::vector<uchar> bytes(jpeg.begin(), jpeg.end());
  const cv::Mat image = cv::imdecode(bytes, cv::IMREAD_COLOR);
  ASSERT_FALSE(image.empty()) << "not a decodable JPEG (" << jpeg.size() << " bytes)";
  ASSERT_EQ(image.cols, vcam::kChartWidth);
  ASSERT_EQ(image.rows, vcam::kChartHeight);
  const int bar_width = vcam::kChartWidth / 8;
  for (int b = 0; b < 8; ++b) {
    const cv::Vec3b got = image.at<cv::Vec3b>(vcam::kChartHeight / 3, b * bar_width + bar_width / 2);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(got[c], vcam::ChartBars()[b][c], 16) << "bar " << b << " channel " << c;
  }
  const int board = vcam::kChartHeight * 2 / 3;
  EXPECT_GT(image.at<cv::Vec3b>(board + 20, 20)[1], 239);  // white first square
  EXPECT_LT(image.at<cv::Vec3b>(board + 20, 60)[1], 16);   // black second one
}

// The label's pixels, which carry the frame number.
cv::Mat ChartLabel(const std::string& jpeg) {
  const std::vector<uchar> bytes(jpeg.begin(), jpeg.end());
  const cv::Mat image = cv::imdecode(bytes, cv::IMREAD_GRAYSCALE);
  return image(cv::Rect(vcam::kChartWidth / 2 - 120, vcam::kChartHeight * 2 / 3 + 50, 240, 60)).clone();
}

TEST_F(VirtualCameraTest, EmptyQueueGivesTheTestChart) {
  auto camera = Open();
  ASSERT_TRUE(camera);
  auto result = camera->Capture({out_, "", true, false, 0});
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  ASSERT_EQ(result->files.size(), 1u);  // a JPEG only: there is no RAW of the chart
  EXPECT_EQ(result->files[0].camera_name, "IMG_0001.JPG");
  ExpectTestChart(*ReadTextFile(result->files[0].path));
}

TEST_F(VirtualCameraTest, PreviewIsALiveFrameThatLeavesTheQueueAndTheCardAlone) {
  const auto sums = QueueShot(1);
  auto camera = Open();
  ASSERT_TRUE(camera);
  auto first = camera->CapturePreview();
  auto second = camera->CapturePreview();
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  ASSERT_TRUE(second.ok()) << second.status().ToString();
  ExpectTestChart(*first);
  ExpectTestChart(*second);
  // Frame 1 and frame 2: the label differs in more than a handful of pixels.
  cv::Mat diff;
  cv::absdiff(ChartLabel(*first), ChartLabel(*second), diff);
  EXPECT_GT(cv::countNonZero(diff > 64), 20);
  EXPECT_TRUE(fs::is_empty(root_ / "card"));
  // The body stays in live view, as a Canon EOS does, until the driver ends it.
  EXPECT_EQ(camera->GetSetting("viewfinder")->value, "1");
  ASSERT_TRUE(camera->EndPreview().ok());
  EXPECT_EQ(camera->GetSetting("viewfinder")->value, "0");
  ASSERT_TRUE(camera->EndPreview().ok());  // not in live view: nothing to set
  EXPECT_EQ(LogCount("set viewfinder 0"), 1);
  // The queued exposure is still the next capture's.
  auto shot = camera->Capture({out_, "", true, false, 2});
  ASSERT_TRUE(shot.ok()) << shot.status().ToString();
  ASSERT_EQ(shot->files.size(), 2u);
  EXPECT_EQ(shot->files[0].sha256, sums.at(".DNG"));
  EXPECT_EQ(shot->files[0].camera_name, "IMG_0001.DNG");  // previews do not count as shots
}

TEST_F(VirtualCameraTest, PreviewThroughTheRenderCommandAndItsFailures) {
  // A preview from a camera whose render command is `script`.
  auto preview_with = [&](const std::string& script) -> StatusOr<std::string> {
    EXPECT_TRUE(WriteFileAtomic(root_ / "render_command", script).ok());
    auto camera = Open();
    if (!camera) return Failed("the camera did not open");
    return camera->CapturePreview();
  };
  const auto frame = preview_with(
      "printf '\\377\\330preview=%s raw=%s jpeg=%s\\377\\331' \"$M23_VCAM_PREVIEW\" \"$M23_VCAM_RAW\" "
      "\"$M23_VCAM_JPEG\" > \"$M23_VCAM_OUT/frame.jpg\"\n");
  ASSERT_TRUE(frame.ok()) << frame.status().ToString();
  EXPECT_EQ(*frame, "\xFF\xD8preview=1 raw=0 jpeg=1\xFF\xD9");
  // A command that fails: the camera's message reaches the caller.
  const auto failed = preview_with("exit 3\n");
  EXPECT_EQ(failed.status().code(), StatusCode::kDeviceError);
  EXPECT_NE(failed.status().message().find("render command"), std::string::npos) << failed.status().message();
  // Bytes that are not a JPEG are refused by the driver, naming the camera.
  const auto garbage = preview_with("printf 'hello' > \"$M23_VCAM_OUT/frame.jpg\"\n");
  EXPECT_EQ(garbage.status().code(), StatusCode::kDeviceError);
  EXPECT_NE(garbage.status().message().find("not a JPEG"), std::string::npos) << garbage.status().message();
  EXPECT_NE(garbage.status().message().find(kModel), std::string::npos) << garbage.status().message();
}

TEST_F(VirtualCameraTest, RenderCommandSourceGetsTheSettings) {
  // The virtual rig's way in: a command renders each shot, told the settings and shot number.
  ASSERT_TRUE(WriteFileAtomic(root_ / "render_command",
                              "printf '\\377\\330iso=%s shot=%s\\377\\331' \"$M23_VCAM_ISO\" \"$M23_VCAM_SHOT\" "
                              "> \"$M23_VCAM_OUT/frame.jpg\"\n")
                  .ok());
  auto camera = Open();
  ASSERT_TRUE(camera);
  ASSERT_TRUE(camera->SetSetting("iso", "800").ok());
  for (int shot = 1; shot <= 2; ++shot) {
    auto result = camera->Capture({out_, "", true, false, 1});
    ASSERT_TRUE(result.ok()) << result.status().ToString();
    ASSERT_EQ(result->files.size(), 1u);
    EXPECT_EQ(*ReadTextFile(result->files[0].path), "\xFF\xD8iso=800 shot=" + std::to_string(shot) + "\xFF\xD9");
  }
}

TEST(GphotoStatus, EachKindOfCodeMapsOnce) {
  EXPECT_TRUE(gphoto2::GphotoStatus(GP_OK, "x").ok());
  EXPECT_EQ(gphoto2::GphotoStatus(GP_ERROR_CAMERA_BUSY, "x").code(), StatusCode::kBusy);
  EXPECT_EQ(gphoto2::GphotoStatus(GP_ERROR_TIMEOUT, "x").code(), StatusCode::kTimeout);
  EXPECT_EQ(gphoto2::GphotoStatus(GP_ERROR_IO_USB_FIND, "x").code(), StatusCode::kDisconnected);
  EXPECT_EQ(gphoto2::GphotoStatus(GP_ERROR_IO, "x").code(), StatusCode::kDisconnected);
  EXPECT_EQ(gphoto2::GphotoStatus(GP_ERROR_BAD_PARAMETERS, "x").code(), StatusCode::kInvalidInput);
  EXPECT_EQ(gphoto2::GphotoStatus(GP_ERROR_FILE_NOT_FOUND, "x").code(), StatusCode::kNotFound);
  const Status other = gphoto2::GphotoStatus(GP_ERROR_CAMERA_ERROR, "capture", "lens cap on");
  EXPECT_EQ(other.code(), StatusCode::kDeviceError);
  EXPECT_EQ(other.device_code(), GP_ERROR_CAMERA_ERROR);
  EXPECT_NE(other.message().find("capture: "), std::string::npos);
  EXPECT_NE(other.message().find("lens cap on"), std::string::npos);
}

TEST(UsbReset, PortPathGivesBusAndDevice) {
  int bus = 0, device = 0;
  ASSERT_TRUE(ParseUsbPort("usb:001,007", &bus, &device).ok());
  EXPECT_EQ(bus, 1);
  EXPECT_EQ(device, 7);
  EXPECT_EQ(ParseUsbPort("usb:", &bus, &device).code(), StatusCode::kInvalidInput);
  EXPECT_EQ(ParseUsbPort("disk:/tmp/vcam", &bus, &device).code(), StatusCode::kInvalidInput);
  EXPECT_EQ(ParseUsbPort("usb:001,007x", &bus, &device).code(), StatusCode::kInvalidInput);
}

TEST_F(VirtualCameraTest, RigCameraCommandRunsEveryAction) {
  CameraCommand command;
  command.use_virtual = true;
  command.virtual_root = root_;
  const CameraOptions defaults;
  auto run = [&](const std::string& action, const std::string& argument = {}) {
    command.action = action;
    command.argument = argument;
    std::ostringstream out;
    const Status s = RunCameraCommand(command, defaults, out);
    EXPECT_TRUE(s.ok()) << action << ": " << s.ToString();
    return out.str();
  };
  EXPECT_NE(run("list").find(kModel), std::string::npos);
  EXPECT_NE(run("summary").find("iso (iso) = 100"), std::string::npos);
  EXPECT_EQ(run("set", "aperture=11"), "aperture = 11\n");
  EXPECT_NE(run("get", "aperture").find("aperture (aperture) = 11"), std::string::npos);
  const auto sums = QueueShot(3);
  command.out_dir = out_;
  command.json = true;
  const Json result = Json::parse(run("capture"));
  ASSERT_EQ(result["files"].size(), 2u);
  EXPECT_EQ(result["files"][0]["sha256"], sums.at(".DNG"));
  // Three previews into one file, each replacing the last whole.
  const fs::path preview = root_ / "preview.jpg";
  command.out_dir = preview;
  const Json frames = Json::parse(run("preview"));
  EXPECT_EQ(frames["frames"].size(), 1u);
  command.repeat = 3;
  const Json three = Json::parse(run("preview"));
  ASSERT_EQ(three["frames"].size(), 3u);
  EXPECT_GT(three["frames_per_second"].get<double>(), 0);
  ExpectTestChart(*ReadTextFile(preview));
  EXPECT_EQ(three["frames"][2]["bytes"].get<uint64_t>(), fs::file_size(preview));
  // Each run left live view at its end.
  EXPECT_EQ(LogCount("set viewfinder 0"), 2);
  command.json = false;
  command.repeat = 0;
  std::ostringstream refused;
  EXPECT_EQ(RunCameraCommand(command, defaults, refused).code(), StatusCode::kInvalidInput);
  command.repeat = 1;
  command.out_dir.clear();
  const Status no_out = RunCameraCommand(command, defaults, refused);
  EXPECT_EQ(no_out.code(), StatusCode::kInvalidInput);
  EXPECT_NE(no_out.message().find("--out FILE"), std::string::npos) << no_out.message();
  command.action = "set";
  command.argument = "iso=123";
  std::ostringstream ignored;
  EXPECT_EQ(RunCameraCommand(command, defaults, ignored).code(), StatusCode::kInvalidInput);
  command.action = "explode";
  EXPECT_EQ(RunCameraCommand(command, defaults, ignored).code(), StatusCode::kInvalidInput);
}

}  // namespace
}  // namespace m23
