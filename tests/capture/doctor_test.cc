// rig doctor on the virtual rig: every check passes on the shipped profile (each channel's pin
// goes high in the simulated firmware), and a setting the camera does not offer fails with advice.
// The virtual rig's working folder (capture/rig_devices.h) is gone however the doctor returns, and
// those of dead processes are removed.
#include "capture/doctor.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>

#include "core/file_util.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {

const DoctorCheck* Find(const DoctorReport& report, const std::string& name) {
  for (const DoctorCheck& c : report.checks) {
    if (c.name == name) return &c;
  }
  return nullptr;
}

namespace fs = std::filesystem;

// The virtual rigs' working folders of process `pid` under the temporary folder.
std::vector<fs::path> WorkDirsOf(pid_t pid) {
  std::vector<fs::path> found;
  const std::string prefix = "merge23d-virtual-rig-" + std::to_string(pid) + "-";
  for (const auto& entry : fs::directory_iterator(fs::temp_directory_path())) {
    if (entry.path().filename().string().rfind(prefix, 0) == 0) found.push_back(entry.path());
  }
  return found;
}

TEST(RigDoctor, VirtualRigPassesEveryCheck) {
  DoctorOptions options;
  options.rig_file = std::string(M23_SOURCE_DIR) + "/config/virtual-rig.toml";
  options.render_executable = M23_MERGE23D;
  options.session_parent = testing::MakeTempDir("doctor");
  const DoctorReport report = RunRigDoctor(options);
  EXPECT_TRUE(report.ok()) << report.ToText();
  for (int channel : {0, 11, 12, 23}) {
    const DoctorCheck* lit = Find(report, "channel " + std::to_string(channel) + " lights");
    ASSERT_NE(lit, nullptr) << report.ToText();
    EXPECT_TRUE(lit->ok);
    EXPECT_EQ(lit->detail, "pin high");
  }
  const DoctorCheck* camera = Find(report, "camera detected");
  ASSERT_NE(camera, nullptr);
  EXPECT_NE(camera->detail.find("merge23d Virtual DSLR"), std::string::npos) << camera->detail;
  ASSERT_NE(Find(report, "disk space"), nullptr);
  EXPECT_TRUE(Find(report, "disk space")->ok);
  EXPECT_TRUE(WorkDirsOf(getpid()).empty()) << "the virtual rig's folder was left behind";
}

TEST(RigDoctor, TheVirtualRigsFoldersAreRemovedHoweverItEnds) {
  // A folder of a process that is gone (a capture killed with -9): a child that has exited.
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) _exit(0);
  int wstatus = 0;
  ASSERT_EQ(waitpid(child, &wstatus, 0), child);
  const fs::path orphan = fs::temp_directory_path() / ("merge23d-virtual-rig-" + std::to_string(child) + "-abcdef");
  fs::create_directories(orphan / "camera");
  // ... and a rig that fails to start: its firmware does not exist.
  DoctorOptions options;
  options.rig_file = std::string(M23_SOURCE_DIR) + "/config/virtual-rig.toml";
  options.render_executable = M23_MERGE23D;
  options.session_parent = testing::MakeTempDir("doctor_nofw");
  options.firmware_elf = (options.session_parent / "missing.elf").string();
  const DoctorReport report = RunRigDoctor(options);
  EXPECT_FALSE(report.ok());
  const DoctorCheck* rig = Find(report, "virtual rig");
  ASSERT_NE(rig, nullptr) << report.ToText();
  EXPECT_FALSE(rig->ok);
  EXPECT_NE(rig->detail.find("missing.elf"), std::string::npos) << rig->detail;
  EXPECT_FALSE(fs::exists(orphan)) << "a dead process's folder was kept";
  EXPECT_TRUE(WorkDirsOf(getpid()).empty()) << "the failed rig's folder was left behind";
}

// The doctor on shipped profile `profile` with its text `from` replaced by `to`, in `dir`.
DoctorReport DoctorOnEditedProfile(const std::string& profile, const std::string& from, const std::string& to,
                                   const fs::path& dir) {
  auto text = ReadTextFile(std::string(M23_SOURCE_DIR) + "/config/" + profile);
  EXPECT_TRUE(text.ok());
  std::string rig = text.ok() ? *text : "";
  const size_t at = rig.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) rig.replace(at, from.size(), to);
  EXPECT_TRUE(WriteFileAtomic(dir / "rig.toml", rig).ok());
  DoctorOptions options;
  options.rig_file = dir / "rig.toml";
  options.render_executable = M23_MERGE23D;
  options.session_parent = dir;
  return RunRigDoctor(options);
}

TEST(RigDoctor, ASettingTheCameraDoesNotOfferFailsWithAdvice) {
  const auto dir = testing::MakeTempDir("doctor_bad");
  const DoctorReport report = DoctorOnEditedProfile("virtual-rig.toml", "iso = \"100\"", "iso = \"123\"", dir);
  EXPECT_FALSE(report.ok());
  const DoctorCheck* iso = Find(report, "camera setting iso");
  ASSERT_NE(iso, nullptr) << report.ToText();
  EXPECT_FALSE(iso->ok);
  EXPECT_NE(iso->detail.find("123"), std::string::npos) << iso->detail;
  EXPECT_NE(iso->advice.find("[camera.settings] iso"), std::string::npos) << iso->advice;
  // The other checks still ran and passed.
  ASSERT_NE(Find(report, "controller hello"), nullptr);
  EXPECT_TRUE(Find(report, "controller hello")->ok);
}

// The near-light profile's highlight shutter is tried on the camera (then the lit one set back);
// one the camera does not offer fails before any session is taken.
TEST(RigDoctor, TheHighlightShutterIsTriedOnTheCamera) {
  const auto dir = testing::MakeTempDir("doctor_highlight");
  for (const std::string shutter : {"1/8000", "1/16000"}) {
    const DoctorReport report = DoctorOnEditedProfile("virtual-near-light.toml", "highlight_shutter = \"1/8000\"",
                                                      "highlight_shutter = \"" + shutter + "\"", dir);
    const DoctorCheck* check = Find(report, "highlight shutter");
    ASSERT_NE(check, nullptr) << report.ToText();
    if (shutter == "1/8000") {
      EXPECT_TRUE(report.ok()) << report.ToText();
      EXPECT_EQ(check->detail, "1/8000, and 1/30 back");
    } else {
      EXPECT_FALSE(report.ok());
      EXPECT_FALSE(check->ok);
      EXPECT_NE(check->detail.find("1/16000"), std::string::npos) << check->detail;
      EXPECT_NE(check->advice.find("[capture] highlight_shutter"), std::string::npos) << check->advice;
    }
  }
}

}  // namespace
}  // namespace m23
