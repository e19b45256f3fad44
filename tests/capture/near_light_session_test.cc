// Near-light calibration of a whole virtual session, as a lab runs it: config/virtual-near-light.toml
// (two mirror balls, 24 LEDs, a highlight frame per LED at 1/8000 s) captured through the real
// drivers and firmware, then `merge23d calibrate`'s CalibrateSession, against the scene's truth.
// Issue 19's bound: each LED's triangulated position within 2 % of its distance.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>

#include "capture/capture_job.h"
#include "capture/session/session.h"
#include "capture/session_calibration.h"
#include "core/file_util.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {

namespace fs = std::filesystem;

// The shipped profile with one view (the lights do not move between views; one view is what
// calibration measures).
fs::path OneViewProfile(const fs::path& dir) {
  auto text = ReadTextFile(fs::path(M23_SOURCE_DIR) / "config" / "virtual-near-light.toml");
  EXPECT_TRUE(text.ok()) << text.status().message();
  std::string s = text.ok() ? *text : "";
  int replaced = 0;
  for (size_t at = s.find("\nviews = 3"); at != std::string::npos; at = s.find("\nviews = 3", at)) {
    s.replace(at, 10, "\nviews = 1");
    ++replaced;
  }
  EXPECT_EQ(replaced, 2) << "[capture] views and [virtual] views";
  const fs::path rig = dir / "near-light.toml";
  EXPECT_TRUE(WriteFileAtomic(rig, s).ok());
  return rig;
}

TEST(NearLightSession, HighlightFramesPutEachLedWithinTwoPercentOfItsDistance) {
  const fs::path dir = testing::MakeTempDir("near_light");
  CaptureJobOptions job;
  job.rig_file = OneViewProfile(dir);
  job.session_dir = dir / "session";
  job.render_executable = M23_MERGE23D;
  job.install_signals = false;
  const CaptureSessionResult captured = RunCaptureJob(job);
  ASSERT_TRUE(captured.usable()) << captured.message;
  EXPECT_EQ(captured.frames_total, 2 * 25);

  auto session = LoadSession(job.session_dir);
  ASSERT_TRUE(session.ok()) << session.status().message();
  EXPECT_EQ(session->header().camera.highlight_shutter, "1/8000");
  ASSERT_EQ(session->frames().size(), 50u);
  for (const FrameRecord& frame : session->frames()) {
    // The exposure each DNG records: the camera honoured both shutters.
    EXPECT_NEAR(frame.exposure.exposure_s, frame.highlight ? 1.0 / 8000 : 1.0 / 30, 1e-6) << frame.Key();
  }

  auto rig = LoadRigConfig(job.rig_file);
  ASSERT_TRUE(rig.ok()) << rig.status().message();
  auto calibrated = CalibrateSession(*session, *rig);
  ASSERT_TRUE(calibrated.ok()) << calibrated.status().message();
  ASSERT_TRUE(calibrated->usable()) << calibrated->message;
  ASSERT_EQ(calibrated->views.size(), 1u);
  const ViewCalibration& view = calibrated->views[0];
  EXPECT_TRUE(view.result.highlight_frames);
  // Highlights whose centroid is a clipped core's (a quarter of the blob or more at the clip level),
  // and those with any clipped pixel.
  int saturated = 0, clipped = 0;
  std::string which;
  for (const CalibratedLight& light : view.result.lights) {
    for (const MirrorObservation& mirror : light.mirrors) {
      saturated += mirror.highlight.saturated ? 1 : 0;
      EXPECT_LE(mirror.highlight.clipped_pixels, 1) << "LED " << light.channel << ", sphere " << mirror.sphere;
      if (mirror.highlight.clipped_pixels == 0) continue;
      ++clipped;
      which += " LED " + std::to_string(light.channel) + " on sphere " + std::to_string(mirror.sphere) + ": " +
               std::to_string(mirror.highlight.clipped_pixels) + " of " + std::to_string(mirror.highlight.pixels) +
               " px;";
    }
  }
  std::printf("highlights with clipped pixels:%s\n", which.c_str());
  const Json& e = view.truth_errors;
  ASSERT_TRUE(e.contains("position_error")) << e.dump();
  const double mean_position = e["position_error"]["mean"], worst_position = e["position_error"]["max"];
  const double mean_direction = e["direction_error_deg"]["mean"], mean_intensity = e["intensity_error"]["mean_abs"];
  std::printf(
      "measured near light from highlight frames: %d positions, mean %.2f%%, worst %.2f%% of the distance; of 48 "
      "highlights %d with a clipped pixel, %d taken as a clipped core; directions %.3f deg mean, intensities %.2f%% "
      "mean\n",
      e["position_error"]["count"].get<int>(), 100 * mean_position, 100 * worst_position, clipped, saturated,
      mean_direction, 100 * mean_intensity);
  EXPECT_EQ(e["position_error"]["count"].get<int>(), 24);
  EXPECT_EQ(saturated, 0);          // at the lit frames' 1/30 s every one is (calibration/virtual_rig_test.cc)
  EXPECT_LT(worst_position, 0.02);  // issue 19: every LED within 2 % of its distance
  // The calibration's other figures stay where the LED ring's are (<= 0.5 deg, <= 2 %).
  EXPECT_LT(mean_direction, 0.5);
  EXPECT_LT(mean_intensity, 0.02);

  // The same session without its highlight frames (a copy whose manifest leaves them out): the
  // lit frames' highlights clip, and the positions are several times worse.
  const fs::path without = dir / "without-highlights";
  fs::copy(job.session_dir, without, fs::copy_options::recursive);
  auto manifest = ReadJsonFile(without / "session.json");
  ASSERT_TRUE(manifest.ok()) << manifest.status().message();
  Json frames = Json::array();
  for (const Json& f : (*manifest)["frames"])
    if (!f.contains("highlight")) frames.push_back(f);
  (*manifest)["frames"] = frames;
  ASSERT_TRUE(WriteJsonFile(without / "session.json", *manifest).ok());
  fs::remove(without / "journal.jsonl");
  auto lit_only = LoadSession(without);
  ASSERT_TRUE(lit_only.ok()) << lit_only.status().message();
  ASSERT_EQ(lit_only->frames().size(), 25u);
  auto from_lit = CalibrateSession(*lit_only, *rig);
  ASSERT_TRUE(from_lit.ok()) << from_lit.status().message();
  ASSERT_EQ(from_lit->views.size(), 1u);
  EXPECT_FALSE(from_lit->views[0].result.highlight_frames);
  int lit_saturated = 0;
  for (const CalibratedLight& light : from_lit->views[0].result.lights) {
    for (const MirrorObservation& mirror : light.mirrors) lit_saturated += mirror.highlight.saturated ? 1 : 0;
  }
  const Json& l = from_lit->views[0].truth_errors;
  ASSERT_TRUE(l.contains("position_error")) << l.dump();
  const double lit_mean = l["position_error"]["mean"], lit_worst = l["position_error"]["max"];
  std::printf(
      "measured near light from the lit frames alone: mean %.2f%%, worst %.2f%% of the distance; %d of 48 "
      "highlights taken as a clipped core; directions %.3f deg mean\n",
      100 * lit_mean, 100 * lit_worst, lit_saturated, l["direction_error_deg"]["mean"].get<double>());
  EXPECT_EQ(lit_saturated, 48);
  EXPECT_GT(lit_worst, worst_position);
  EXPECT_GT(lit_mean, mean_position);

  // A highlight frame in which its LED did not light (a copy whose LED 5 highlight frame is the
  // ambient highlight frame's file): that light's highlights come from its lit frame, flagged.
  const fs::path dark = dir / "dark-highlight";
  fs::copy(job.session_dir, dark, fs::copy_options::recursive);
  auto dark_manifest = ReadJsonFile(dark / "session.json");
  ASSERT_TRUE(dark_manifest.ok()) << dark_manifest.status().message();
  Json ambient_files;
  for (const Json& f : (*dark_manifest)["frames"])
    if (f.contains("highlight") && f["light"] == kAmbientLight) ambient_files = f["files"];
  ASSERT_FALSE(ambient_files.is_null());
  for (Json& f : (*dark_manifest)["frames"])
    if (f.contains("highlight") && f["light"] == 5) f["files"] = ambient_files;
  ASSERT_TRUE(WriteJsonFile(dark / "session.json", *dark_manifest).ok());
  fs::remove(dark / "journal.jsonl");
  auto dark_session = LoadSession(dark);
  ASSERT_TRUE(dark_session.ok()) << dark_session.status().message();
  auto from_dark = CalibrateSession(*dark_session, *rig);
  ASSERT_TRUE(from_dark.ok()) << from_dark.status().message();
  ASSERT_TRUE(from_dark->usable()) << from_dark->message;
  for (const CalibratedLight& light : from_dark->views[0].result.lights) {
    const bool flagged = std::find(light.flags.begin(), light.flags.end(), "highlight_frame_dark") != light.flags.end();
    EXPECT_EQ(flagged, light.channel == 5) << "LED " << light.channel;
    EXPECT_TRUE(light.position_in_cam.has_value()) << "LED " << light.channel;
  }

  // lights.json says where the highlights came from.
  auto lights = ReadJsonFile(job.session_dir / "calib" / "lights.json");
  ASSERT_TRUE(lights.ok()) << lights.status().message();
  EXPECT_EQ((*lights)["highlights_from"], "highlight frames");
}

}  // namespace
}  // namespace m23
