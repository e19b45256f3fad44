// rig doctor on the virtual rig: every check passes on the shipped profile (each channel's pin
// goes high in the simulated firmware), and a setting the camera does not offer fails with advice.
#include "capture/doctor.h"

#include <gtest/gtest.h>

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
}

TEST(RigDoctor, ASettingTheCameraDoesNotOfferFailsWithAdvice) {
  const auto dir = testing::MakeTempDir("doctor_bad");
  auto text = ReadTextFile(std::string(M23_SOURCE_DIR) + "/config/virtual-rig.toml");
  ASSERT_TRUE(text.ok());
  std::string rig = *text;
  const std::string from = "iso = \"100\"";
  rig.replace(rig.find(from), from.size(), "iso = \"123\"");
  ASSERT_TRUE(WriteFileAtomic(dir / "rig.toml", rig).ok());
  DoctorOptions options;
  options.rig_file = dir / "rig.toml";
  options.render_executable = M23_MERGE23D;
  options.session_parent = dir;
  const DoctorReport report = RunRigDoctor(options);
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

}  // namespace
}  // namespace m23
