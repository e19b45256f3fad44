// kill -9 at random moments of a capture, then resume, repeated: no completed frame is lost, none
// is duplicated, no half-written file is left under a final name, and the manifest stays valid.
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <random>
#include <set>
#include <thread>

#include "capture/session/session.h"
#include "tests/testing/testing.h"

extern char** environ;

namespace m23 {
namespace {
namespace fs = std::filesystem;

constexpr int kViews = 3, kLights = 6;  // as crash_helper.cc's plan
constexpr int kFrames = kViews * (kLights + 1);

// Starts the helper on `dir`; its pid.
pid_t StartHelper(const fs::path& dir) {
  const std::string helper = M23_SESSION_CRASH_HELPER;
  const std::string dir_arg = dir.string();
  char* argv[] = {const_cast<char*>(helper.c_str()), const_cast<char*>(dir_arg.c_str()), nullptr};
  pid_t pid = -1;
  EXPECT_EQ(posix_spawn(&pid, helper.c_str(), nullptr, nullptr, argv, environ), 0) << helper;
  return pid;
}

// Waits for `pid`; its exit code, or -signal when it was killed.
int Wait(pid_t pid) {
  int status = 0;
  EXPECT_EQ(waitpid(pid, &status, 0), pid);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status);
}

// No temporary (".x.part-N") file anywhere: resume removed what the kills left.
void ExpectNoStrayFiles(const fs::path& dir) {
  for (const auto& entry : fs::recursive_directory_iterator(dir)) {
    const std::string name = entry.path().filename().string();
    EXPECT_EQ(name.find(".part-"), std::string::npos) << entry.path();
  }
}

TEST(SessionCrash, KillNineAtRandomMomentsThenResume) {
  const fs::path root = testing::MakeTempDir("crash");
  std::mt19937 rng(20261213);
  constexpr int kKills = 16;
  int kills = 0, sessions = 0, kills_with_orphans = 0, kills_before_manifest = 0, kills_mid_frames = 0;
  // How long one whole run takes here (start-up, about half of it, included), so that the kill
  // points spread over the run on a loaded machine too.
  const auto start = std::chrono::steady_clock::now();
  ASSERT_EQ(Wait(StartHelper(root / "calibration")), 0);
  const int run_ms =
      static_cast<int>(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count());
  while (kills < kKills) {
    const fs::path dir = root / ("session" + std::to_string(sessions++));
    size_t recorded = 0;  // frames recorded so far in this session: never goes down
    for (;;) {
      const pid_t pid = StartHelper(dir);
      const int delay_ms = std::uniform_int_distribution<int>(run_ms * 35 / 100, run_ms)(rng);
      std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms));
      ::kill(pid, SIGKILL);
      const int code = Wait(pid);
      if (code == -SIGKILL)
        ++kills;
      else
        ASSERT_EQ(code, 0) << "the helper failed";
      if (!fs::exists(dir / "session.json")) {
        ++kills_before_manifest;
        if (kills >= kKills) break;
        continue;
      }
      // At every kill point the session loads: manifest + journal valid, every recorded
      // frame's file in place with its checksum.
      auto session = LoadSession(dir);
      ASSERT_TRUE(session.ok()) << "after a kill at " << delay_ms << " ms: " << session.status().ToString();
      EXPECT_GE(session->frames().size(), recorded) << "a completed frame was lost";
      recorded = session->frames().size();
      if (code == -SIGKILL && recorded > 0 && recorded < static_cast<size_t>(kFrames)) ++kills_mid_frames;
      if (!session->unreferenced_files().empty()) ++kills_with_orphans;
      // Temporary files may be left here (a kill inside an AtomicOutput); resume removes them.
      if (code == 0 || kills >= kKills) break;
    }
    // Finish it: resume to completion.
    const int code = Wait(StartHelper(dir));
    ASSERT_EQ(code, 0);
    auto session = LoadSession(dir);
    ASSERT_TRUE(session.ok()) << session.status().ToString();
    EXPECT_EQ(session->status(), SessionStatus::kComplete);
    ASSERT_EQ(session->frames().size(), static_cast<size_t>(kFrames));
    std::set<std::string> keys;
    for (const FrameRecord& frame : session->frames()) EXPECT_TRUE(keys.insert(frame.Key()).second) << frame.Key();
    EXPECT_EQ(keys.size(), static_cast<size_t>(kFrames));
    EXPECT_TRUE(session->unreferenced_files().empty());
    ExpectNoStrayFiles(dir);
    // The manifest alone (without the journal) says the same.
    auto manifest = ReadJsonFile(dir / "session.json");
    ASSERT_TRUE(manifest.ok());
    EXPECT_EQ(manifest->at("frames").size(), static_cast<size_t>(kFrames));
    EXPECT_EQ(manifest->at("status").at("state"), "complete");
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf(
      "one run %d ms; %d kills over %d sessions of %d frames in %.1f s: %d between frames, %d left an unjournaled "
      "frame "
      "file, %d came before session.json existed\n",
      run_ms, kills, sessions, kFrames, seconds, kills_mid_frames, kills_with_orphans, kills_before_manifest);
  EXPECT_GE(kills_mid_frames, kKills / 5) << "the kill points should land among the frames";
}

}  // namespace
}  // namespace m23
