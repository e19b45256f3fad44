// The sequencer against the fakes: a complete session, injected faults (busy camera, disconnect,
// serial drop, a black frame, saturation), the lights off on every way out, stop and resume.
#include "capture/session/sequencer.h"

#include <gtest/gtest.h>

#include <csignal>
#include <set>
#include <sstream>

#include "core/file_util.h"
#include "tests/capture/session/fake_rig.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {
namespace fs = std::filesystem;
using testing::FakeRig;
using testing::FakeRigOptions;
using testing::FakeRigPlan;
using testing::RecordingStage;

CaptureSessionResult RunOn(FakeRig& rig, const CapturePlan& plan, const fs::path& dir, Stage* stage,
                           const std::atomic<bool>* stop = nullptr) {
  SequencerDevices devices;
  devices.camera = &rig.camera();
  devices.lights = &rig.lights();
  devices.stage = stage;
  devices.stop = stop;
  return RunSequencer(plan, devices, {dir, "fake-rig", "name = \"fake-rig\"\n"});
}

// Every frame of the plan recorded once, checksums right (LoadSession verifies them).
void ExpectCompleteSession(const fs::path& dir, int views, int lights) {
  auto session = LoadSession(dir);
  ASSERT_TRUE(session.ok()) << session.status().ToString();
  EXPECT_EQ(session->status(), SessionStatus::kComplete);
  EXPECT_EQ(session->frames().size(), static_cast<size_t>(views * (lights + 1)));
  std::set<std::string> keys;
  for (const FrameRecord& frame : session->frames()) EXPECT_TRUE(keys.insert(frame.Key()).second) << frame.Key();
  for (int v = 0; v < views; ++v) {
    EXPECT_NE(session->FindFrame(v, kAmbientLight), nullptr);
    for (int c = 0; c < lights; ++c) EXPECT_NE(session->FindFrame(v, c), nullptr) << v << "/" << c;
  }
  EXPECT_TRUE(session->unreferenced_files().empty());
}

TEST(Sequencer, CompleteSession) {
  const fs::path dir = testing::MakeTempDir("seq") / "session";
  FakeRig rig;
  RecordingStage stage;
  const CaptureSessionResult result = RunOn(rig, FakeRigPlan(2, 4), dir, &stage);
  ASSERT_TRUE(result.usable()) << result.BriefReport();
  EXPECT_EQ(result.frames_total, 10);
  EXPECT_EQ(result.frames_captured, 10);
  EXPECT_EQ(result.frames_skipped, 0);
  EXPECT_EQ(result.device_retries, 0);
  EXPECT_EQ(result.frame_retries, 0);
  EXPECT_GT(result.mean_timings.total_ms, 0);
  EXPECT_EQ(stage.views, (std::vector<int>{0, 1}));
  // Ambient with everything off, then each LED lit during its own exposure.
  EXPECT_EQ(rig.lit_at_shot(), (std::vector<int>{-1, 0, 1, 2, 3, -1, 0, 1, 2, 3}));
  EXPECT_EQ(rig.lights().lit_channel(), -1);
  EXPECT_EQ(rig.camera().GetSetting("image_format")->value, "Large Fine JPEG");
  ExpectCompleteSession(dir, 2, 4);
  auto session = LoadSession(dir);
  const FrameRecord* lit = session->FindFrame(1, 3);
  const FrameRecord* ambient = session->FindFrame(1, kAmbientLight);
  EXPECT_GT(lit->exposure.high_level, 3 * ambient->exposure.high_level);
  EXPECT_EQ(lit->files[0].path, "frames/v01/l03.jpg");
  EXPECT_EQ(*ReadTextFile(dir / "rig.toml"), "name = \"fake-rig\"\n");
  EXPECT_FALSE(fs::exists(dir / "frames/.incoming") && !fs::is_empty(dir / "frames/.incoming"));
}

TEST(Sequencer, BusyCameraAndSerialDropAreRetried) {
  const fs::path dir = testing::MakeTempDir("seq");
  FakeRig rig;
  RecordingStage stage;
  rig.camera().FailNext(Busy("fake camera busy"), 2);          // the first setting, twice
  rig.lights().FailNext(2, Timeout("fake serial: no reply"));  // the first AllOff, twice
  const CaptureSessionResult result = RunOn(rig, FakeRigPlan(1, 3), dir, &stage);
  ASSERT_TRUE(result.usable()) << result.BriefReport();
  EXPECT_EQ(result.device_retries, 4);
  ExpectCompleteSession(dir, 1, 3);
  EXPECT_EQ(rig.lights().lit_channel(), -1);
}

TEST(Sequencer, CorruptedDownloadIsTakenAgainNotFatal) {
  const fs::path dir = testing::MakeTempDir("seq");
  FakeRig rig;
  RecordingStage stage;
  rig.camera().CorruptNext(1);  // the ambient frame of view 0 arrives cut in half
  const CaptureSessionResult result = RunOn(rig, FakeRigPlan(1, 3), dir, &stage);
  ASSERT_TRUE(result.usable()) << result.BriefReport();
  EXPECT_EQ(result.frame_retries, 1);
  EXPECT_EQ(rig.camera().capture_count(), 5);  // 4 frames, one of them twice
  ExpectCompleteSession(dir, 1, 3);
  // Every exposure corrupted: the frame fails, naming the corruption, after its retries.
  const fs::path failed = testing::MakeTempDir("seq");
  FakeRig bad;
  bad.camera().CorruptNext(100);
  const CaptureSessionResult stopped = RunOn(bad, FakeRigPlan(1, 3), failed, &stage);
  EXPECT_FALSE(stopped.usable());
  EXPECT_NE(stopped.message.find("is corrupted"), std::string::npos) << stopped.message;
  EXPECT_EQ(bad.camera().capture_count(), 3);  // frame_retries = 2
}

TEST(Sequencer, PersistentSerialTimeoutFailsWithLightsOff) {
  const fs::path dir = testing::MakeTempDir("seq");
  RecordingStage stage;
  CapturePlan plan = FakeRigPlan(1, 3);
  plan.device_retries = 2;
  // The controller stops answering: AllOff fails 3 times (1 + 2 retries), then answers again.
  const fs::path dir2 = dir;
  FakeRig rig2;
  rig2.lights().FailNext(3, Timeout("fake serial: no reply"));
  const CaptureSessionResult result = RunOn(rig2, plan, dir2, &stage);
  ASSERT_EQ(result.outcome, CaptureOutcome::kFailed);
  EXPECT_EQ(result.status.code(), StatusCode::kTimeout);
  EXPECT_NE(result.message.find("light controller: all off (still failing after 2 retries)"), std::string::npos)
      << result.message;
  EXPECT_EQ(rig2.lights().lit_channel(), -1);
  EXPECT_EQ(rig2.lights().calls().back(), "off") << "the guard turned the lights off";
  auto session = LoadSession(dir2);
  ASSERT_TRUE(session.ok());
  EXPECT_EQ(session->status(), SessionStatus::kFailed);
}

TEST(Sequencer, SerialDropMidSession) {
  // Retried: the LED-off after shot 3 times out twice, then the controller answers again.
  const fs::path dir = testing::MakeTempDir("seq");
  FakeRigOptions options;
  options.light_faults_at_shot[3] = {2, Timeout("fake serial: no reply")};
  FakeRig rig(options);
  RecordingStage stage;
  const CaptureSessionResult result = RunOn(rig, FakeRigPlan(1, 4), dir, &stage);
  ASSERT_TRUE(result.usable()) << result.BriefReport();
  EXPECT_EQ(result.device_retries, 2);
  ExpectCompleteSession(dir, 1, 4);
  // Permanent: the controller is gone after shot 3; the guard's AllOff reaches it once it is back.
  const fs::path dir2 = testing::MakeTempDir("seq");
  options.light_faults_at_shot[3] = {1, Disconnected("serial port /dev/ttyACM0 vanished")};
  FakeRig rig2(options);
  const CaptureSessionResult failed = RunOn(rig2, FakeRigPlan(1, 4), dir2, &stage);
  ASSERT_EQ(failed.outcome, CaptureOutcome::kFailed);
  EXPECT_NE(failed.message.find("view 0 (view0), light 1 (l01): light controller: all off: serial port /dev/ttyACM0"),
            std::string::npos)
      << failed.message;
  EXPECT_EQ(rig2.lights().lit_channel(), -1);
  EXPECT_EQ(rig2.lights().calls().back(), "off");
  auto session = LoadSession(dir2);
  ASSERT_TRUE(session.ok());
  EXPECT_EQ(session->frames().size(), 2u) << "the frame whose LED could not be turned off is not recorded";
}

TEST(Sequencer, CameraDisconnectStopsWithAClearMessage) {
  const fs::path dir = testing::MakeTempDir("seq");
  FakeRigOptions options;
  options.failing_shots[4] = Disconnected("giving up on camera merge23d Fake DSLR on fake: (cable?)");
  FakeRig rig(options);
  RecordingStage stage;
  const CaptureSessionResult result = RunOn(rig, FakeRigPlan(2, 4), dir, &stage);
  ASSERT_EQ(result.outcome, CaptureOutcome::kFailed);
  EXPECT_EQ(result.status.code(), StatusCode::kDisconnected);
  EXPECT_NE(result.message.find("view 0 (view0), light 2 (l02): camera: giving up on camera"), std::string::npos)
      << result.message;
  EXPECT_EQ(result.frames_captured, 3);
  EXPECT_EQ(rig.lights().lit_channel(), -1);
  EXPECT_EQ(rig.lights().calls().back(), "off");
  auto session = LoadSession(dir);
  ASSERT_TRUE(session.ok()) << session.status().ToString();
  EXPECT_EQ(session->status(), SessionStatus::kFailed);
  EXPECT_NE(session->status_message().find("l02"), std::string::npos);
  EXPECT_EQ(session->frames().size(), 3u);
  // The camera is back: resuming takes the rest.
  FakeRig rig2;
  const CaptureSessionResult resumed = RunOn(rig2, FakeRigPlan(2, 4), dir, &stage);
  ASSERT_TRUE(resumed.usable()) << resumed.BriefReport();
  EXPECT_EQ(resumed.frames_skipped, 3);
  EXPECT_EQ(resumed.frames_captured, 7);
  ExpectCompleteSession(dir, 2, 4);
}

TEST(Sequencer, BlackFrameIsRetakenThenFails) {
  const fs::path dir = testing::MakeTempDir("seq");
  FakeRigOptions options;
  options.dead_channels = {2};
  FakeRig rig(options);
  RecordingStage stage;
  CapturePlan plan = FakeRigPlan(1, 4);
  plan.frame_check.frame_retries = 2;
  const CaptureSessionResult result = RunOn(rig, plan, dir, &stage);
  ASSERT_EQ(result.outcome, CaptureOutcome::kFailed);
  EXPECT_EQ(result.frame_retries, 2);
  EXPECT_NE(result.message.find("view 0 (view0), light 2 (l02): black frame: LED 2 (l02) did not light?"),
            std::string::npos)
      << result.message;
  EXPECT_NE(result.message.find("(all 3 exposures rejected)"), std::string::npos) << result.message;
  EXPECT_EQ(rig.lights().lit_channel(), -1);
  EXPECT_FALSE(fs::exists(dir / "frames/v00/l02.jpg")) << "a rejected frame is not kept under its final name";
  auto session = LoadSession(dir);
  ASSERT_TRUE(session.ok());
  EXPECT_EQ(session->frames().size(), 3u);  // ambient, l00, l01
  EXPECT_TRUE(session->unreferenced_files().empty());
}

TEST(Sequencer, OneDarkShotIsRetakenAndPasses) {
  const fs::path dir = testing::MakeTempDir("seq");
  FakeRigOptions options;
  options.dead_shots = {3};  // l01's first exposure
  FakeRig rig(options);
  RecordingStage stage;
  const CaptureSessionResult result = RunOn(rig, FakeRigPlan(1, 3), dir, &stage);
  ASSERT_TRUE(result.usable()) << result.BriefReport();
  EXPECT_EQ(result.frame_retries, 1);
  EXPECT_EQ(rig.camera().capture_count(), 5);
  ExpectCompleteSession(dir, 1, 3);
}

TEST(Sequencer, SaturatedFrameFails) {
  const fs::path dir = testing::MakeTempDir("seq");
  FakeRigOptions options;
  options.saturating_channels = {1};
  FakeRig rig(options);
  RecordingStage stage;
  CapturePlan plan = FakeRigPlan(1, 3);
  plan.frame_check.frame_retries = 0;
  const CaptureSessionResult result = RunOn(rig, plan, dir, &stage);
  ASSERT_EQ(result.outcome, CaptureOutcome::kFailed);
  EXPECT_NE(result.message.find("light 1 (l01): saturated: 100.0% of the pixels are clipped (at most 2.0% allowed)"),
            std::string::npos)
      << result.message;
  EXPECT_EQ(rig.lights().lit_channel(), -1);
}

TEST(Sequencer, StopThenResumeWithoutDuplicates) {
  const fs::path dir = testing::MakeTempDir("seq");
  std::atomic<bool> stop{false};
  FakeRigOptions options;
  options.stop_at_shot = 4;
  options.stop = &stop;
  FakeRig rig(options);
  RecordingStage stage;
  const CaptureSessionResult result = RunOn(rig, FakeRigPlan(2, 4), dir, &stage, &stop);
  ASSERT_EQ(result.outcome, CaptureOutcome::kInterrupted) << result.BriefReport();
  EXPECT_EQ(result.frames_captured, 4) << "the exposure under way when the stop came is finished and kept";
  EXPECT_EQ(rig.lights().lit_channel(), -1);
  auto session = LoadSession(dir);
  ASSERT_TRUE(session.ok());
  EXPECT_EQ(session->status(), SessionStatus::kInterrupted);
  EXPECT_EQ(session->frames().size(), 4u);

  stop = false;
  FakeRig rig2;
  const CaptureSessionResult resumed = RunOn(rig2, FakeRigPlan(2, 4), dir, &stage, &stop);
  ASSERT_TRUE(resumed.usable()) << resumed.BriefReport();
  EXPECT_EQ(resumed.frames_skipped, 4);
  EXPECT_EQ(resumed.frames_captured, 6);
  EXPECT_EQ(rig2.lit_at_shot(), (std::vector<int>{3, -1, 0, 1, 2, 3}));
  ExpectCompleteSession(dir, 2, 4);
  // A complete session resumed again takes nothing.
  FakeRig rig3;
  const CaptureSessionResult again = RunOn(rig3, FakeRigPlan(2, 4), dir, &stage, &stop);
  EXPECT_TRUE(again.usable());
  EXPECT_EQ(again.frames_captured, 0);
  EXPECT_EQ(rig3.camera().capture_count(), 0);
}

TEST(Sequencer, ResumeWithAnotherPlanIsRefused) {
  const fs::path dir = testing::MakeTempDir("seq");
  FakeRig rig;
  RecordingStage stage;
  ASSERT_TRUE(RunOn(rig, FakeRigPlan(1, 2), dir, &stage).usable());
  const CaptureSessionResult result = RunOn(rig, FakeRigPlan(1, 3), dir, &stage);
  EXPECT_EQ(result.outcome, CaptureOutcome::kFailed);
  EXPECT_NE(result.message.find("the plan's lights differ from the session's"), std::string::npos) << result.message;
}

// A session written before the lights' nominal positions were recorded resumes with a plan that
// has them; a plan whose positions differ from recorded ones does not.
TEST(Sequencer, ResumeOfASessionWithoutRecordedPositions) {
  const fs::path dir = testing::MakeTempDir("seq");
  std::atomic<bool> stop{false};
  FakeRigOptions options;
  options.stop_at_shot = 2;
  options.stop = &stop;
  FakeRig rig(options);
  RecordingStage stage;
  ASSERT_EQ(RunOn(rig, FakeRigPlan(1, 3), dir, &stage, &stop).outcome, CaptureOutcome::kInterrupted);
  CapturePlan with_positions = FakeRigPlan(1, 3);
  for (LightInfo& l : with_positions.lights) l.nominal_position = Eigen::Vector3d(0.1 * l.channel, 0, 0.1);
  stop = false;
  FakeRig rig2;
  const CaptureSessionResult resumed = RunOn(rig2, with_positions, dir, &stage, &stop);
  ASSERT_TRUE(resumed.usable()) << resumed.BriefReport();
  EXPECT_FALSE(LoadSession(dir)->lights()[0].nominal_position);  // the session keeps what it recorded

  const fs::path dir2 = testing::MakeTempDir("seq");
  FakeRig rig3;
  ASSERT_TRUE(RunOn(rig3, with_positions, dir2, &stage).usable());
  with_positions.lights[1].nominal_position = Eigen::Vector3d(0.5, 0, 0.1);
  FakeRig rig4;
  const CaptureSessionResult moved = RunOn(rig4, with_positions, dir2, &stage);
  EXPECT_EQ(moved.outcome, CaptureOutcome::kFailed);
  EXPECT_NE(moved.message.find("the plan's lights differ from the session's"), std::string::npos) << moved.message;
}

TEST(Sequencer, FlashIsArmedAndHandheldWaitsForTheOperator) {
  const fs::path dir = testing::MakeTempDir("seq");
  FakeRig rig;
  CapturePlan plan = FakeRigPlan(1, 0);
  plan.lights = {{0, "flash0", LightKind::kFlash, std::nullopt}, {1, "hand1", LightKind::kHandheld, std::nullopt}};
  std::istringstream in("\n");
  std::ostringstream out;
  PromptOperator person(in, out);
  SequencerDevices devices;
  devices.camera = &rig.camera();
  devices.lights = &rig.lights();
  devices.person = &person;
  // The fake scene lights nothing for a hand-held light: its frame is dark, so the check is off.
  plan.frame_check.min_lit_over_ambient = 1;
  plan.frame_check.min_lit_increase = 0;
  const CaptureSessionResult result = RunSequencer(plan, devices, {dir, "fake-rig", ""});
  ASSERT_TRUE(result.usable()) << result.BriefReport();
  EXPECT_EQ(rig.lit_at_shot(), (std::vector<int>{-1, 0, -1}));
  EXPECT_NE(out.str().find("place the light at position 1 (hand1) and press Enter"), std::string::npos) << out.str();
  const std::vector<std::string> calls = rig.lights().calls();
  EXPECT_NE(std::find(calls.begin(), calls.end(), "arm 0"), calls.end());
  // No answer from the operator: interrupted, resumable.
  const fs::path dir2 = testing::MakeTempDir("seq");
  std::istringstream empty("");
  PromptOperator silent(empty, out);
  devices.person = &silent;
  FakeRig rig2;
  devices.camera = &rig2.camera();
  devices.lights = &rig2.lights();
  const CaptureSessionResult stopped = RunSequencer(plan, devices, {dir2, "fake-rig", ""});
  EXPECT_EQ(stopped.outcome, CaptureOutcome::kInterrupted) << stopped.BriefReport();
  EXPECT_EQ(stopped.frames_captured, 2);
}

TEST(Sequencer, IntervalOperatorAndPromptStage) {
  const fs::path dir = testing::MakeTempDir("seq");
  FakeRig rig;
  CapturePlan plan = FakeRigPlan(2, 0);
  plan.lights = {{0, "", LightKind::kHandheld, std::nullopt}};
  plan.ambient_frame = false;
  plan.frame_check.min_lit_over_ambient = 1;
  plan.frame_check.min_lit_increase = 0;
  plan.handheld_interval_ms = 30;
  std::istringstream in("\n");
  std::ostringstream out;
  PromptStage stage(in, out);
  SequencerDevices devices;
  devices.camera = &rig.camera();
  devices.stage = &stage;
  const CaptureSessionResult result = RunSequencer(plan, devices, {dir, "fake-rig", ""});
  ASSERT_TRUE(result.usable()) << result.BriefReport();
  EXPECT_GE(result.mean_timings.light_ms, 29);
  EXPECT_EQ(out.str(), "Turn the object to view 1 (view1) and press Enter.\n");
  auto session = LoadSession(dir);
  ASSERT_TRUE(session.ok());
  EXPECT_EQ(session->frames().size(), 2u);
  EXPECT_EQ(session->lights()[0].name, "l00");
  EXPECT_EQ(session->lights()[0].kind, LightKind::kHandheld);
}

TEST(Sequencer, StopSignalsSetTheFlag) {
  std::atomic<bool> stop{false};
  {
    auto guard = InstallStopSignals(&stop);
    std::raise(SIGTERM);
    EXPECT_TRUE(stop.load());
    stop = false;
    std::raise(SIGINT);
    EXPECT_TRUE(stop.load());
  }
  struct sigaction current {};
  sigaction(SIGINT, nullptr, &current);
  EXPECT_EQ(current.sa_handler, SIG_DFL) << "the previous handler is back";
}

// With a highlight shutter each view ends with every light again at that shutter, recorded as
// highlight frames; the lit frames' shutter is set back after them, and a resume that stops among
// them takes only the missing ones.
CapturePlan HighlightPlan(int views, int lights) {
  CapturePlan plan = FakeRigPlan(views, lights);
  plan.camera_settings["shutter"] = "1/30";
  plan.highlight_shutter = "1/250";
  return plan;
}

TEST(Sequencer, HighlightFramesAtTheirShutterAfterEachView) {
  const fs::path dir = testing::MakeTempDir("seq") / "session";
  FakeRigOptions options;
  options.exif_exposure = true;  // each frame's EXIF says the shutter it was taken at
  FakeRig rig(options);
  RecordingStage stage;
  const CaptureSessionResult result = RunOn(rig, HighlightPlan(2, 3), dir, &stage);
  ASSERT_TRUE(result.usable()) << result.BriefReport();
  EXPECT_EQ(result.frames_total, 16);
  EXPECT_EQ(result.frames_captured, 16);
  const std::vector<int> view_lights = {-1, 0, 1, 2, -1, 0, 1, 2};
  std::vector<int> lights = view_lights;
  lights.insert(lights.end(), view_lights.begin(), view_lights.end());
  EXPECT_EQ(rig.lit_at_shot(), lights);
  const std::vector<std::string> view_shutters = {"1/30", "1/30", "1/30", "1/30", "1/250", "1/250", "1/250", "1/250"};
  std::vector<std::string> shutters = view_shutters;
  shutters.insert(shutters.end(), view_shutters.begin(), view_shutters.end());
  EXPECT_EQ(rig.shutter_at_shot(), shutters);
  EXPECT_EQ(rig.camera().GetSetting("shutter")->value, "1/30");  // set back
  EXPECT_EQ(rig.lights().lit_channel(), -1);

  auto session = LoadSession(dir);
  ASSERT_TRUE(session.ok()) << session.status().ToString();
  EXPECT_EQ(session->header().camera.highlight_shutter, "1/250");
  EXPECT_EQ(session->frames().size(), 16u);
  for (int v = 0; v < 2; ++v) {
    EXPECT_EQ(session->FramesOfView(v).size(), 4u) << "the highlight frames are not the view's frames";
    for (int light = -1; light < 3; ++light) {
      const FrameRecord* lit = session->FindFrame(v, light);
      const FrameRecord* highlight = session->FindFrame(v, light, true);
      ASSERT_NE(lit, nullptr);
      ASSERT_NE(highlight, nullptr);
      EXPECT_FALSE(lit->highlight);
      EXPECT_TRUE(highlight->highlight);
      EXPECT_NE(lit->files[0].path, highlight->files[0].path);
      EXPECT_NEAR(lit->exposure.exposure_s, 1.0 / 30, 1e-9);
      EXPECT_NEAR(highlight->exposure.exposure_s, 1.0 / 250, 1e-9);
    }
  }
  EXPECT_EQ(session->FindFrame(1, 2, true)->files[0].path, "frames/v01/l02-highlight.jpg");
  EXPECT_EQ(session->FindFrame(0, kAmbientLight, true)->Key(), "v00/ambient-highlight");
}

// A camera that keeps the lit frames' shutter (its files say so) gives no highlight frame: each
// is retaken, then the session fails naming the exposure; the lit frames stay recorded.
TEST(Sequencer, HighlightFrameAtTheWrongExposureIsRefused) {
  const fs::path dir = testing::MakeTempDir("seq");
  FakeRigOptions options;
  options.exif_exposure = true;
  options.exif_fixed_shutter = "1/30";
  FakeRig rig(options);
  RecordingStage stage;
  const CaptureSessionResult result = RunOn(rig, HighlightPlan(1, 2), dir, &stage);
  EXPECT_EQ(result.outcome, CaptureOutcome::kFailed);
  EXPECT_NE(result.message.find("view 0 (view0), ambient highlight frame: exposed 0.0333333 s, not the highlight "
                                "shutter 1/250 (0.004 s) (all 3 exposures rejected)"),
            std::string::npos)
      << result.message;
  EXPECT_EQ(rig.camera().capture_count(), 3 + 3);
  EXPECT_EQ(rig.camera().GetSetting("shutter")->value, "1/30");
  auto session = LoadSession(dir);
  ASSERT_TRUE(session.ok()) << session.status().ToString();
  EXPECT_EQ(session->frames().size(), 3u);
  EXPECT_EQ(session->FindFrame(0, kAmbientLight, true), nullptr);
}

TEST(Sequencer, ResumeAmongTheHighlightFrames) {
  const fs::path dir = testing::MakeTempDir("seq");
  std::atomic<bool> stop{false};
  FakeRigOptions options;
  options.stop_at_shot = 5;  // view 0: ambient, 0, 1, then highlight frames ambient, 0 (stop), 1
  options.stop = &stop;
  FakeRig rig(options);
  RecordingStage stage;
  ASSERT_EQ(RunOn(rig, HighlightPlan(2, 2), dir, &stage, &stop).outcome, CaptureOutcome::kInterrupted);
  EXPECT_EQ(rig.camera().GetSetting("shutter")->value, "1/30") << "set back when the run stops";
  // A plan with another highlight shutter does not resume it.
  CapturePlan other = HighlightPlan(2, 2);
  other.highlight_shutter = "1/125";
  stop = false;
  FakeRig rig2;
  const CaptureSessionResult refused = RunOn(rig2, other, dir, &stage, &stop);
  EXPECT_EQ(refused.outcome, CaptureOutcome::kFailed);
  EXPECT_NE(refused.message.find("highlight shutter"), std::string::npos) << refused.message;
  EXPECT_EQ(rig2.camera().capture_count(), 0);

  FakeRig rig3;
  const CaptureSessionResult resumed = RunOn(rig3, HighlightPlan(2, 2), dir, &stage, &stop);
  ASSERT_TRUE(resumed.usable()) << resumed.BriefReport();
  EXPECT_EQ(resumed.frames_skipped, 5);
  EXPECT_EQ(resumed.frames_captured, 7);
  EXPECT_EQ(rig3.lit_at_shot(), (std::vector<int>{1, -1, 0, 1, -1, 0, 1}));
  EXPECT_EQ(rig3.shutter_at_shot(),
            (std::vector<std::string>{"1/250", "1/30", "1/30", "1/30", "1/250", "1/250", "1/250"}));
  auto session = LoadSession(dir);
  ASSERT_TRUE(session.ok()) << session.status().ToString();
  EXPECT_EQ(session->frames().size(), 12u);
}

TEST(Sequencer, HighlightShutterIsChecked) {
  CapturePlan plan = HighlightPlan(1, 2);
  EXPECT_TRUE(plan.Check().ok()) << plan.Check().ToString();
  plan.highlight_shutter = "fast";
  EXPECT_EQ(plan.Check().message(), "plan.highlight_shutter: shutter speed 'fast': expected e.g. 1/60, 0.5 or 2s");
  plan.highlight_shutter = "1/15";
  EXPECT_EQ(plan.Check().message(),
            "plan.highlight_shutter: '1/15' must be shorter than the lit frames' shutter '1/30'");
  plan = HighlightPlan(1, 2);
  plan.camera_settings.erase("shutter");
  EXPECT_NE(plan.Check().message().find("plan.highlight_shutter: '1/250' needs the lit frames' shutter"),
            std::string::npos)
      << plan.Check().message();
  plan = HighlightPlan(1, 2);
  plan.lights[1].kind = LightKind::kFlash;
  EXPECT_NE(plan.Check().message().find("plan.highlight_shutter: highlight frames need LEDs"), std::string::npos)
      << plan.Check().message();
  // A shutter the camera does not offer stops the run before the first highlight frame; the lit
  // frames stay recorded and the camera at their shutter.
  const fs::path dir = testing::MakeTempDir("seq");
  FakeRig rig;
  plan = HighlightPlan(1, 2);
  plan.highlight_shutter = "1/320";
  RecordingStage stage;
  const CaptureSessionResult result = RunOn(rig, plan, dir, &stage);
  EXPECT_EQ(result.outcome, CaptureOutcome::kFailed);
  EXPECT_NE(result.message.find("camera: shutter = 1/320 (highlight frames)"), std::string::npos) << result.message;
  EXPECT_EQ(rig.camera().capture_count(), 3);  // the lit frames are kept
  EXPECT_EQ(LoadSession(dir)->frames().size(), 3u);
  EXPECT_EQ(rig.camera().GetSetting("shutter")->value, "1/30");
}

TEST(Sequencer, PlanCheckNamesTheField) {
  CapturePlan plan = FakeRigPlan(1, 2);
  EXPECT_TRUE(plan.Check().ok());
  plan.views.clear();
  EXPECT_NE(plan.Check().message().find("plan.views"), std::string::npos);
  plan = FakeRigPlan(1, 2);
  plan.lights[1].channel = 0;
  EXPECT_NE(plan.Check().message().find("plan.lights[1].channel: duplicate channel 0"), std::string::npos);
  plan = FakeRigPlan(1, 2);
  plan.frame_check.max_saturated_fraction = 1.5;
  EXPECT_EQ(plan.Check().message(), "plan: max_saturated_fraction: must be in [0, 1], got 1.5");
  plan = FakeRigPlan(1, 2);
  plan.frame_check.frame_retries = -1;
  EXPECT_EQ(plan.Check().message(), "plan: frame_retries: must be >= 0, got -1");
  plan = FakeRigPlan(1, 2);
  plan.lights[0].nominal_direction = Eigen::Vector3d(1, 1, 0);
  EXPECT_NE(plan.Check().message().find("plan.lights[0].nominal_direction"), std::string::npos);
  // A bad camera setting is refused before the first frame, naming it.
  const fs::path dir = testing::MakeTempDir("seq");
  FakeRig rig;
  plan = FakeRigPlan(1, 2);
  plan.camera_settings["iso"] = "250";
  RecordingStage stage;
  const CaptureSessionResult result = RunOn(rig, plan, dir, &stage);
  EXPECT_EQ(result.outcome, CaptureOutcome::kFailed);
  EXPECT_NE(result.message.find("camera: setting iso = 250"), std::string::npos) << result.message;
  EXPECT_EQ(rig.camera().capture_count(), 0);
}

}  // namespace
}  // namespace m23
