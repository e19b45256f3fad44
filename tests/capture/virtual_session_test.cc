// Captures on the virtual rig through the real drivers, and checks what lands on disk against the
// scene's truth: every frame present once with its checksum, each lit frame showing the LED the
// firmware lit (the matte sphere's brightness as the closed form predicts), the ambient frame
// dark; then kill -9 of `merge23d capture` mid-session and `--resume` to completion.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <stdlib.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <numbers>
#include <random>
#include <sstream>
#include <thread>

#include "capture/capture_job.h"
#include "capture/session/session.h"
#include "capture/virtual/scene.h"
#include "capture/virtual/shot.h"
#include "core/file_util.h"
#include "image/decode.h"
#include "tests/testing/testing.h"
#include "tests/testing/virtual_rig.h"

namespace m23 {
namespace {

namespace fs = std::filesystem;

// A small virtual rig: 2 views x 4 LEDs at 320 x 240, so a session takes seconds.
std::string SmallRig(int views) {
  return testing::SmallVirtualRig(
      "[0, 3, 12, 18]", views,
      "object = \"sphere\"\nwidth_px = 320\nheight_px = 240\nfocal_px = 750\nsamples_per_pixel = 1\n");
}

fs::path WriteRig(const fs::path& dir, int views) {
  const fs::path rig = dir / "rig.toml";
  EXPECT_TRUE(WriteFileAtomic(rig, SmallRig(views)).ok());
  return rig;
}

// The 5 x 5 pixels around the matte sphere's centre.
std::vector<cv::Point> MattePixels(const virtual_rig::VirtualScene& scene) {
  const virtual_rig::SphereImage matte = scene.SphereInImage(1);
  std::vector<cv::Point> pixels;
  for (int dy = -2; dy <= 2; ++dy) {
    for (int dx = -2; dx <= 2; ++dx) {
      pixels.emplace_back(static_cast<int>(std::lround(matte.center_px.x())) + dx,
                          static_cast<int>(std::lround(matte.center_px.y())) + dy);
    }
  }
  return pixels;
}

// Mean decoded green level over those pixels.
double MatteLevel(const fs::path& frame, const virtual_rig::VirtualScene& scene) {
  auto decoded = DecodeImage(frame);
  EXPECT_TRUE(decoded.ok()) << decoded.status().message();
  if (!decoded.ok()) return -1;
  double sum = 0;
  const auto pixels = MattePixels(scene);
  for (const cv::Point& p : pixels) sum += decoded->image.at<cv::Vec3w>(p)[1];
  return sum / pixels.size();
}

// The closed form over the same pixels: rho/pi * I cos / d^2 where each pixel's ray meets the
// sphere (no shadow reaches the sphere's front from these LEDs).
double ExpectedMatteRadiance(const virtual_rig::VirtualScene& scene, int channel) {
  const virtual_rig::SphereTarget& matte = scene.spheres()[1];
  double sum = 0;
  const auto pixels = MattePixels(scene);
  for (const cv::Point& px : pixels) {
    const Eigen::Vector3d d = scene.intrinsics().Unproject({double(px.x), double(px.y)}).normalized();
    const double b = d.dot(matte.center_in_cam);
    const double t = b - std::sqrt(b * b - matte.center_in_cam.squaredNorm() + matte.radius_m * matte.radius_m);
    const Eigen::Vector3d p = t * d, n = (p - matte.center_in_cam).normalized();
    const double cosine = std::max(0.0, n.dot(scene.LightDirection(channel, p)));
    sum += matte.reflectance / std::numbers::pi * scene.Irradiance(channel, p) * cosine;
  }
  return sum / pixels.size();
}

TEST(VirtualSession, CapturesEveryFrameAndEachShowsTheLedTheFirmwareLit) {
  const fs::path dir = testing::MakeTempDir("virtual_session");
  const fs::path rig_file = WriteRig(dir, 2);
  CaptureJobOptions job;
  job.rig_file = rig_file;
  job.session_dir = dir / "session";
  job.render_executable = M23_MERGE23D;
  job.install_signals = false;
  const CaptureSessionResult result = RunCaptureJob(job);
  ASSERT_TRUE(result.usable()) << result.message;
  EXPECT_EQ(result.frames_total, 2 * (1 + 4));
  EXPECT_EQ(result.frames_captured, 10);

  auto session = LoadSession(job.session_dir);  // verifies every checksum
  ASSERT_TRUE(session.ok()) << session.status().message();
  EXPECT_EQ(session->status(), SessionStatus::kComplete);
  ASSERT_EQ(session->frames().size(), 10u);
  EXPECT_TRUE(fs::exists(job.session_dir / "truth" / "scene.json"));
  EXPECT_TRUE(fs::exists(job.session_dir / "truth" / "views" / "001" / "normals.exr"));

  // The matte sphere's centre under each LED against the closed form: rho/pi * I cos / d^2,
  // times the sensor's gain; decoded to 0..65535 with the black level removed.
  auto rig = LoadRigConfig(rig_file);
  ASSERT_TRUE(rig.ok());
  auto scene = virtual_rig::VirtualScene::Create(*rig->virtual_scene);
  ASSERT_TRUE(scene.ok());
  const auto& o = *rig->virtual_scene;
  const double to_decoded = 65535.0 / (o.white_level - o.black_level);
  for (int view = 0; view < 2; ++view) {
    const FrameRecord* ambient = session->FindFrame(view, kAmbientLight);
    ASSERT_NE(ambient, nullptr);
    EXPECT_LT(MatteLevel(session->PathOf(ambient->files[0]), **scene), 20) << "ambient frame of view " << view;
    for (int channel : {0, 3, 12, 18}) {
      const FrameRecord* frame = session->FindFrame(view, channel);
      ASSERT_NE(frame, nullptr) << "view " << view << " channel " << channel;
      const double expected = ExpectedMatteRadiance(**scene, channel) * o.gain_counts / 30.0 * to_decoded;
      // Shot noise of the 25-pixel mean: about 0.1%; the 0.6 px blur mixes in neighbours.
      EXPECT_NEAR(MatteLevel(session->PathOf(frame->files[0]), **scene), expected, 0.01 * expected)
          << "view " << view << " channel " << channel;
    }
  }
}

TEST(VirtualSession, TurntableViewsRunUnattendedAndEachFrameShowsTheRecordedAngle) {
  // 8 views of a turntable driven through the firmware in simavr: the job homes it, turns it to
  // each view and records the angle; every frame's DNG says where the step pulses counted on the
  // simulated pins had put the table at that exposure.
  const fs::path dir = testing::MakeTempDir("virtual_turntable");
  const fs::path rig_file = dir / "rig.toml";
  ASSERT_TRUE(WriteFileAtomic(rig_file, testing::SmallVirtualRig("[0, 7, 14, 21]", 8,
                                                                 "object = \"sphere\"\nwidth_px = 160\nheight_px = "
                                                                 "120\nfocal_px = 375\nsamples_per_pixel = 1\n"))
                  .ok());
  std::istringstream no_operator;  // a prompt would read end-of-input and cancel the session
  std::ostringstream prompts;
  CaptureJobOptions job;
  job.rig_file = rig_file;
  job.session_dir = dir / "session";
  job.render_executable = M23_MERGE23D;
  job.install_signals = false;
  job.in = &no_operator;
  job.out = &prompts;
  const auto start = std::chrono::steady_clock::now();
  const CaptureSessionResult result = RunCaptureJob(job);
  ASSERT_TRUE(result.usable()) << result.message;
  EXPECT_EQ(prompts.str(), "");
  EXPECT_EQ(result.frames_captured, 8 * 5);

  auto session = LoadSession(job.session_dir);
  ASSERT_TRUE(session.ok()) << session.status().message();
  auto rig = LoadRigConfig(rig_file);
  ASSERT_TRUE(rig.ok());
  for (const ViewInfo& view : session->views()) {
    ASSERT_TRUE(view.stage_angle_deg.has_value()) << view.name;
    EXPECT_DOUBLE_EQ(*view.stage_angle_deg, 45.0 * view.index);
    EXPECT_TRUE(view.tied);
    ASSERT_TRUE(view.nominal_cam_from_world.has_value());
    const Rigid3d truth = virtual_rig::TurntablePose(*rig->virtual_scene, view.index);
    EXPECT_LT(view.nominal_cam_from_world->rotation.angularDistance(truth.rotation), 1e-9);
    for (const FrameRecord* frame : session->FramesOfView(view.index)) {
      const auto shot = virtual_rig::ReadShotState(session->PathOf(frame->files[0]));
      ASSERT_TRUE(shot.ok()) << shot.status().message();
      // Within one step of the recorded angle (here exactly: 45 degrees is 400 steps).
      EXPECT_LE(std::abs(static_cast<double>(shot->turntable_steps) - rig->stage.StepsOf(*view.stage_angle_deg)), 1.0)
          << view.name << " frame of light " << frame->light;
      EXPECT_EQ(shot->lit_mask, frame->light == kAmbientLight ? 0u : 1ull << frame->light);
    }
  }
  std::printf("[measured] 8-view turntable session (40 frames at 160x120) in %.1f s, no prompt\n",
              std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
}

// Runs `merge23d capture` with `args` in a child; returns its pid.
pid_t Spawn(const std::vector<std::string>& args, const fs::path& log) {
  const pid_t pid = fork();
  if (pid == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    dup2(fd, 1);
    dup2(fd, 2);
    std::vector<char*> argv;
    for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  return pid;
}

// Waits for `pid` until `limit` seconds after `since`; kills it (SIGKILL) if it is still running
// then. Returns its wait status.
int WaitAtMost(pid_t pid, std::chrono::steady_clock::time_point since, double limit) {
  int status = 0;
  while (waitpid(pid, &status, WNOHANG) == 0) {
    if (std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count() >= limit) {
      kill(pid, SIGKILL);
      waitpid(pid, &status, 0);
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return status;
}

TEST(VirtualSession, KillNineThenResumeCompletesWithoutLossOrDuplicates) {
  const fs::path dir = testing::MakeTempDir("virtual_resume");
  const fs::path rig_file = WriteRig(dir, 2);
  const fs::path session = dir / "session";
  const fs::path log = dir / "capture.log";
  std::mt19937 rng(7);
  std::vector<std::string> args = {M23_MERGE23D, "capture", "--rig", rig_file.string(), "--out", session.string()};
  int kills = 0;
  for (int round = 0; round < 8; ++round) {
    const pid_t pid = Spawn(args, log);
    // Kill at a random moment: while starting, between frames, mid-download or mid-journal.
    std::this_thread::sleep_for(std::chrono::milliseconds(std::uniform_int_distribution<int>(300, 2500)(rng)));
    int status = 0;
    if (waitpid(pid, &status, WNOHANG) == 0) {
      kill(pid, SIGKILL);
      waitpid(pid, &status, 0);
      ++kills;
    } else if (WIFEXITED(status) && WEXITSTATUS(status) == 0) {
      break;  // finished before the kill
    }
    if (fs::exists(session / "session.json")) args = {M23_MERGE23D, "capture", "--resume", session.string()};
    // After every kill the session on disk must be loadable with all recorded frames intact.
    if (fs::exists(session / "session.json")) {
      auto loaded = LoadSession(session);
      ASSERT_TRUE(loaded.ok()) << "after kill " << kills << ": " << loaded.status().message();
    }
  }
  // Finish it.
  const pid_t pid = Spawn(args, log);
  int status = 0;
  waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << *ReadTextFile(log);
  EXPECT_GE(kills, 3);
  auto loaded = LoadSession(session);
  ASSERT_TRUE(loaded.ok()) << loaded.status().message();
  EXPECT_EQ(loaded->status(), SessionStatus::kComplete);
  ASSERT_EQ(loaded->frames().size(), 10u);
  for (int view = 0; view < 2; ++view) {
    EXPECT_NE(loaded->FindFrame(view, kAmbientLight), nullptr);
    for (int channel : {0, 3, 12, 18}) EXPECT_NE(loaded->FindFrame(view, channel), nullptr);
  }
  EXPECT_TRUE(loaded->unreferenced_files().empty());
  // The killed captures' virtual-rig folders were cleaned up by the runs after them.
  int left = 0;
  for (const auto& entry : fs::directory_iterator(fs::temp_directory_path())) {
    const std::string name = entry.path().filename().string();
    if (name.rfind("merge23d-virtual-rig-", 0) != 0) continue;
    const pid_t owner = static_cast<pid_t>(std::atol(name.c_str() + std::string("merge23d-virtual-rig-").size()));
    if (owner > 0 && kill(owner, 0) != 0) ++left;
  }
  EXPECT_EQ(left, 0) << "virtual-rig folders of dead captures left in " << fs::temp_directory_path();
}

// Issue 16: SIGTERM early in a capture, while the firmware boots in simavr, during the
// controller's handshake (banner wait and HELLO) or at the first frames: the capture ends by
// itself within its handshake's own timeouts (2.5 s banner, 4 x 200 ms HELLO) plus a frame, with
// exit 1 and a message, its virtual-rig folder removed, and whatever session it made loadable.
// A signal in the first milliseconds, before the handler is installed, ends it by the default
// action, and it has made nothing by then.
TEST(VirtualSession, SigtermWhileStartingEndsCleanlyWithinTheHandshakeTimeouts) {
  const fs::path dir = testing::MakeTempDir("virtual_sigterm");
  const fs::path rig_file = WriteRig(dir, 2);
  for (int delay_ms : {20, 50, 100, 150, 200, 300, 700, 1200, 2000}) {
    const fs::path session = dir / ("session-" + std::to_string(delay_ms));
    const fs::path log = dir / ("capture-" + std::to_string(delay_ms) + ".log");
    const pid_t pid = Spawn({M23_MERGE23D, "capture", "--rig", rig_file.string(), "--out", session.string()}, log);
    std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms));
    kill(pid, SIGTERM);
    const auto signalled = std::chrono::steady_clock::now();
    const int status = WaitAtMost(pid, signalled, 15);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - signalled).count();
    const std::string text = *ReadTextFile(log);
    std::printf("SIGTERM at %d ms: %s %d after %.2f s%s\n", delay_ms, WIFEXITED(status) ? "exit" : "signal",
                WIFEXITED(status) ? WEXITSTATUS(status) : WTERMSIG(status), seconds,
                fs::exists(session / "session.json") ? ", session created" : ", no session yet");
    ASSERT_LT(seconds, 6.0) << "SIGTERM at " << delay_ms << " ms took " << seconds << " s:\n" << text;
    if (WIFSIGNALED(status)) {  // before the capture installed its handler: it had made nothing yet
      EXPECT_EQ(WTERMSIG(status), SIGTERM);
      EXPECT_FALSE(fs::exists(session / "session.json")) << text;
      for (const auto& entry : fs::directory_iterator(fs::temp_directory_path())) {
        EXPECT_NE(entry.path().filename().string().rfind("merge23d-virtual-rig-" + std::to_string(pid) + "-", 0), 0u)
            << entry.path() << " made before the handler";
      }
      continue;
    }
    if (WEXITSTATUS(status) == 0) {  // it had finished before the signal
      EXPECT_EQ(LoadSession(session)->status(), SessionStatus::kComplete);
      continue;
    }
    EXPECT_EQ(WEXITSTATUS(status), 1) << text;
    EXPECT_NE(text.find("interrupted"), std::string::npos) << "SIGTERM at " << delay_ms << " ms:\n" << text;
    EXPECT_FALSE(fs::exists(fs::temp_directory_path() / ("merge23d-virtual-rig-" + std::to_string(pid))));
    for (const auto& entry : fs::directory_iterator(fs::temp_directory_path())) {
      EXPECT_NE(entry.path().filename().string().rfind("merge23d-virtual-rig-" + std::to_string(pid) + "-", 0), 0u)
          << entry.path() << " left behind";
    }
    if (fs::exists(session / "session.json")) {
      auto loaded = LoadSession(session);
      ASSERT_TRUE(loaded.ok()) << loaded.status().message();
      EXPECT_NE(loaded->status(), SessionStatus::kComplete);
    }
  }
}

// ... and a signal during a handshake that gets no answer (a port where nothing speaks our
// protocol: a pseudo-terminal nobody reads): the capture still ends by itself once the
// handshake's timeouts run out (banner 2.5 s, then 4 HELLOs of 200 ms), exit 1, naming the port.
TEST(VirtualSession, SigtermDuringAHandshakeNobodyAnswersEndsWithinItsTimeouts) {
  const fs::path dir = testing::MakeTempDir("handshake_sigterm");
  const int master = posix_openpt(O_RDWR | O_NOCTTY);
  ASSERT_GE(master, 0);
  ASSERT_EQ(grantpt(master), 0);
  ASSERT_EQ(unlockpt(master), 0);
  const std::string port = ptsname(master);
  const fs::path rig_file = dir / "rig.toml";
  ASSERT_TRUE(WriteFileAtomic(rig_file,
                              "[rig]\nname = \"silent\"\n[camera]\ndriver = \"fake\"\n[lights]\n"
                              "channels = [0]\n[lights.controller]\nkind = \"serial\"\nport = \"" +
                                  port + "\"\n[capture]\nviews = 1\n")
                  .ok());
  const fs::path log = dir / "capture.log";
  const auto started = std::chrono::steady_clock::now();
  const pid_t pid = Spawn({M23_MERGE23D, "capture", "--rig", rig_file.string(), "--out", (dir / "s").string()}, log);
  std::this_thread::sleep_for(std::chrono::milliseconds(800));  // inside the 2.5 s banner wait
  kill(pid, SIGTERM);
  const int status = WaitAtMost(pid, started, 20);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  close(master);
  const std::string text = *ReadTextFile(log);
  std::printf("SIGTERM during a silent handshake: %s %d after %.2f s from the start\n",
              WIFEXITED(status) ? "exit" : "signal", WIFEXITED(status) ? WEXITSTATUS(status) : WTERMSIG(status),
              seconds);
  ASSERT_LT(seconds, 2.5 + 4 * 0.2 + 2.0) << text;  // the handshake's own timeouts, and a margin to start
  ASSERT_TRUE(WIFEXITED(status)) << text;
  EXPECT_EQ(WEXITSTATUS(status), 1) << text;
  EXPECT_NE(text.find(port), std::string::npos) << text;
  EXPECT_FALSE(fs::exists(dir / "s" / "session.json"));
}

}  // namespace
}  // namespace m23
