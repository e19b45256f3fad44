// merge23d process on a small virtual-rig session (captured through the real drivers): the whole
// chain against the scene's truth, every step skipped on a second run, only the affected steps
// redone after a parameter change, a failing run that leaves good outputs alone, and kill -9 in
// the middle of a step followed by a resume.
#include "pipeline/process.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <map>
#include <thread>

#include "capture/capture_job.h"
#include "capture/rig_config.h"
#include "capture/session/session.h"
#include "capture/session_calibration.h"
#include "core/file_util.h"
#include "core/mesh_io.h"
#include "tests/testing/testing.h"
#include "tests/testing/virtual_rig.h"

namespace m23 {
namespace {

namespace fs = std::filesystem;

const std::string kRig = testing::ProcessingTestRig();

class ProcessTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(testing::MakeTempDir("process"));
    ASSERT_TRUE(WriteFileAtomic(*dir_ / "rig.toml", kRig).ok());
    CaptureJobOptions job;
    job.rig_file = *dir_ / "rig.toml";
    job.session_dir = *dir_ / "session";
    job.render_executable = M23_MERGE23D;
    job.install_signals = false;
    const CaptureSessionResult capture = RunCaptureJob(job);
    ASSERT_TRUE(capture.usable()) << capture.message;
  }
  static fs::path Session() { return *dir_ / "session"; }
  static const StepOutcome& Step(const ProcessResult& r, const std::string& name) {
    for (const StepOutcome& s : r.steps) {
      if (s.name == name) return s;
    }
    static StepOutcome none;
    return none;
  }
  static fs::path* dir_;
};
fs::path* ProcessTest::dir_ = nullptr;

TEST_F(ProcessTest, WholeChainAgainstTheTruthThenSkipsThenRedoesOnlyWhatChanged) {
  ProcessOptions options;
  options.session = Session();
  const ProcessResult first = RunProcess(options);
  ASSERT_TRUE(first.status.ok()) << first.status.message() << "\n" << first.Summary();
  for (const StepOutcome& s : first.steps) EXPECT_EQ(s.state, "done") << s.name;
  const Json& m = first.metrics;
  std::printf("measured: %s\n", m.dump().c_str());
  // Calibration on 16-pixel balls: directions within a degree, intensities within 3%.
  EXPECT_LT(m["calibrate"]["v00"]["direction_error_mean_deg"].get<double>(), 1.0);
  EXPECT_LT(m["calibrate"]["v00"]["intensity_error_mean"].get<double>(), 0.03);
  // Photometric normals against the rendered truth (8 near LEDs, shadows, specular lobe).
  EXPECT_LT(m["ps"]["v00"]["normal_error_mean_deg"].get<double>(), 5.0);
  EXPECT_LT(m["ps"]["v01"]["normal_error_mean_deg"].get<double>(), 5.0);
  // The enhanced mesh's normals are closer to the truth than the coarse mesh's (measured 0.74 with
  // one pass, the default; 0.77 with three). Its positions are not, on this small rig: alignment
  // drifts ~1 degree and ~7% of the size in depth from the exact turntable pose (the camera's long
  // lens leaves depth nearly unconstrained; `[align] depth_prior_weight = 0.01` holds it to ~2.6%),
  // and the enhanced surface follows the misplaced maps (rms ratio 1.3). At the default 1024 x 768
  // the rms ratio is 0.50: see the closing note of issue 5.
  EXPECT_LT(m["merge"]["normal_ratio"].get<double>(), 0.85);
  EXPECT_TRUE(fs::exists(first.run_dir / "report" / "report.html"));
  EXPECT_TRUE(fs::exists(first.run_dir / "merge" / "enhanced.ply"));

  const ProcessResult again = RunProcess(options);
  ASSERT_TRUE(again.status.ok()) << again.status.message();
  for (const StepOutcome& s : again.steps) EXPECT_EQ(s.state, "skipped") << s.name;

  // One enhancement parameter changes: only merge and report are redone.
  const fs::path config = *dir_ / "enhance.toml";
  ASSERT_TRUE(WriteFileAtomic(config, "[enhance]\nposition_weight = 0.001\n").ok());
  options.config = config;
  const ProcessResult changed = RunProcess(options);
  ASSERT_TRUE(changed.status.ok()) << changed.status.message();
  for (const char* s : {"calibrate", "ps", "align"}) EXPECT_EQ(Step(changed, s).state, "skipped") << s;
  EXPECT_EQ(Step(changed, "merge").state, "done");
  EXPECT_EQ(Step(changed, "report").state, "done");

  // A config value out of bounds is refused before any step runs.
  const std::string align_stamp = *ReadTextFile(first.run_dir / "align" / "stamp.json");
  ASSERT_TRUE(WriteFileAtomic(config, "[align]\nmax_evaluations = 10\n").ok());  // below the minimum of 50
  const ProcessResult refused = RunProcess(options);
  EXPECT_EQ(refused.status.code(), StatusCode::kInvalidInput);
  EXPECT_NE(refused.status.message().find("max_evaluations"), std::string::npos) << refused.status.message();
  EXPECT_TRUE(refused.steps.empty());

  // A run that fails inside align (its coarse mesh does not parse: the hash of the file is fine,
  // reading it is not) leaves the good align outputs as they were and no temporary folder.
  ASSERT_TRUE(WriteFileAtomic(config, "[enhance]\nposition_weight = 0.001\n").ok());
  const fs::path broken = *dir_ / "broken.ply";
  ASSERT_TRUE(WriteFileAtomic(broken, "ply\nformat ascii 1.0\nelement vertex 3\nend_header\n0 0\n").ok());
  options.mesh = broken;
  const ProcessResult bad = RunProcess(options);
  EXPECT_FALSE(bad.status.ok());
  EXPECT_EQ(Step(bad, "calibrate").state, "skipped");
  EXPECT_EQ(Step(bad, "ps").state, "skipped");
  EXPECT_EQ(Step(bad, "align").state, "failed") << bad.status.message();
  EXPECT_NE(bad.status.message().find("broken.ply"), std::string::npos) << bad.status.message();
  EXPECT_EQ(*ReadTextFile(first.run_dir / "align" / "stamp.json"), align_stamp);
  for (const auto& entry : fs::directory_iterator(first.run_dir)) {
    EXPECT_EQ(entry.path().filename().string().find(".align.tmp"), std::string::npos) << entry.path();
  }
}

// `merge23d merge` on what process's steps read (its coarse mesh, its photometric views with
// their initial poses) gives process's mesh: one pipeline, the same defaults.
TEST_F(ProcessTest, MergeCommandGivesProcessesMesh) {
  ProcessOptions options;
  options.session = Session();  // the default run: only what another test changed is redone
  const ProcessResult processed = RunProcess(options);
  ASSERT_TRUE(processed.status.ok()) << processed.status.message();
  const fs::path out = *dir_ / "merged.ply";
  const std::string command = std::string(M23_MERGE23D) + " --log-level off merge --mesh " +
                              (processed.run_dir / "align" / "coarse.ply").string() + " --views " +
                              (processed.run_dir / "ps" / "views").string() + " --out " + out.string();
  ASSERT_EQ(std::system(command.c_str()), 0) << command;
  const auto a = ReadMesh(processed.run_dir / "merge" / "enhanced.ply");
  const auto b = ReadMesh(out);
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_EQ(a->vertices.size(), b->vertices.size());
  ASSERT_EQ(a->faces, b->faces);
  const double radius = BoundingSphere(a->vertices).radius;
  double worst = 0;
  for (size_t i = 0; i < a->vertices.size(); ++i) worst = std::max(worst, (a->vertices[i] - b->vertices[i]).norm());
  EXPECT_LT(worst, 1e-9 * radius) << "largest vertex difference " << worst / radius << " of the radius";
}

// process --all over a folder holding the session: the summary table names it, "ok", with its
// key metrics (every step is up to date after the test above, or done now).
TEST_F(ProcessTest, AllSessionsUnderAFolderWithASummaryTable) {
  const std::string command = std::string(M23_MERGE23D) + " --log-level off process --all " + dir_->string() +
                              " --jobs 2 > " + (*dir_ / "all.txt").string() + " 2>&1";
  ASSERT_EQ(std::system(command.c_str()), 0) << *ReadTextFile(*dir_ / "all.txt");
  const std::string table = *ReadTextFile(*dir_ / "all.txt");
  EXPECT_NE(table.find(Session().string()), std::string::npos) << table;
  EXPECT_NE(table.find(" ok"), std::string::npos) << table;
  EXPECT_NE(table.find("normals x"), std::string::npos) << table;
}

TEST_F(ProcessTest, ARunFolderLinkedOutOfTheSessionIsRefusedAndNothingThereChanges) {
  const fs::path outside = *dir_ / "elsewhere";
  ASSERT_TRUE(WriteFileAtomic(outside / "calibrate" / "stamp.json", "someone's file").ok());
  fs::create_directories(Session() / "processed");
  fs::create_directory_symlink(outside, Session() / "processed" / "linked");
  ProcessOptions options;
  options.session = Session();
  options.run = "linked";
  options.steps = {"calibrate"};
  const ProcessResult r = RunProcess(options);
  fs::remove(Session() / "processed" / "linked");
  ASSERT_FALSE(r.status.ok());
  EXPECT_EQ(r.status.code(), StatusCode::kInvalidInput);
  EXPECT_NE(r.status.message().find("outside"), std::string::npos) << r.status.message();
  EXPECT_EQ(*ReadTextFile(outside / "calibrate" / "stamp.json"), "someone's file");
  EXPECT_EQ(std::distance(fs::recursive_directory_iterator(outside), fs::recursive_directory_iterator()), 2);
}

// Issue 16: symlinks at the other levels of a session. `calibrate` writes calib/ (or
// calib.failed/) in the session: a link out in either place is refused before any work, and the
// files over there stay as they were. A rig.toml that is a link is only read.
TEST_F(ProcessTest, CalibrationNeverWritesThroughALinkOutOfTheSession) {
  auto session = LoadSession(Session());
  ASSERT_TRUE(session.ok()) << session.status().ToString();
  auto rig = LoadRigConfig(Session() / "rig.toml");
  ASSERT_TRUE(rig.ok()) << rig.status().ToString();
  const fs::path outside = *dir_ / "someone-elses-calib";
  ASSERT_TRUE(WriteFileAtomic(outside / "calibration.json", "someone's file").ok());
  for (const char* name : {"calib", "calib.failed"}) {
    fs::remove_all(Session() / name);
    fs::create_directory_symlink(outside, Session() / name);
    auto result = CalibrateSession(*session, *rig);
    fs::remove(Session() / name);
    ASSERT_FALSE(result.ok()) << name;
    EXPECT_EQ(result.status().code(), StatusCode::kInvalidInput) << result.status().ToString();
    EXPECT_NE(result.status().message().find("outside"), std::string::npos) << result.status().message();
    EXPECT_EQ(*ReadTextFile(outside / "calibration.json"), "someone's file");
    EXPECT_EQ(std::distance(fs::directory_iterator(outside), fs::directory_iterator()), 1);
  }
  // The profile through a link: read, never written (nothing in the session writes rig.toml but
  // the capture that creates it).
  const fs::path rig_copy = *dir_ / "rig-elsewhere.toml";
  fs::copy_file(Session() / "rig.toml", rig_copy, fs::copy_options::overwrite_existing);
  const std::string before = *ReadTextFile(rig_copy);
  fs::rename(Session() / "rig.toml", *dir_ / "rig-original.toml");
  fs::create_symlink(rig_copy, Session() / "rig.toml");
  ProcessOptions options;
  options.session = Session();
  options.run = "linked-rig";
  options.steps = {"calibrate"};
  const ProcessResult r = RunProcess(options);
  fs::remove(Session() / "rig.toml");
  fs::rename(*dir_ / "rig-original.toml", Session() / "rig.toml");
  EXPECT_TRUE(r.status.ok()) << r.status.ToString();
  EXPECT_EQ(*ReadTextFile(rig_copy), before);
}

// Issue 16: a calibration that is not usable (here the profile expects three mirror spheres
// where the session shows one) goes to calib.failed/, and the good calib/ of an earlier run stays
// byte for byte as it was.
TEST_F(ProcessTest, UnusableCalibrationLeavesTheGoodOneAsItWas) {
  auto session = LoadSession(Session());
  ASSERT_TRUE(session.ok()) << session.status().ToString();
  auto rig = LoadRigConfig(Session() / "rig.toml");
  ASSERT_TRUE(rig.ok()) << rig.status().ToString();
  fs::remove_all(Session() / "calib");
  fs::remove_all(Session() / "calib.failed");
  auto good = CalibrateSession(*session, *rig);
  ASSERT_TRUE(good.ok()) << good.status().ToString();
  ASSERT_TRUE(good->usable()) << good->message;
  std::map<std::string, std::string> before;
  for (const auto& entry : fs::recursive_directory_iterator(Session() / "calib")) {
    if (entry.is_regular_file()) before[entry.path().string()] = *ReadTextFile(entry.path());
  }
  ASSERT_FALSE(before.empty());

  RigConfig wrong = *rig;
  wrong.spheres.mirror_count = 3;
  auto bad = CalibrateSession(*session, wrong);
  ASSERT_TRUE(bad.ok()) << bad.status().ToString();  // it ran, and says it is not usable
  EXPECT_FALSE(bad->usable());
  EXPECT_NE(bad->message.find("left as it was"), std::string::npos) << bad->message;
  EXPECT_TRUE(fs::exists(Session() / "calib.failed" / "calibration.json"));
  std::map<std::string, std::string> after;
  for (const auto& entry : fs::recursive_directory_iterator(Session() / "calib")) {
    if (entry.is_regular_file()) after[entry.path().string()] = *ReadTextFile(entry.path());
  }
  EXPECT_EQ(after, before);
  fs::remove_all(Session() / "calib");
  fs::remove_all(Session() / "calib.failed");
}

// Issue 16: a malformed calibrate/<view>/spheres.json (edited by hand, or another tool's) is bad
// input naming the file and what was expected; nlohmann's exceptions do not escape the step.
TEST_F(ProcessTest, MalformedSpheresFileIsNamed) {
  ProcessOptions options;
  options.session = Session();
  options.run = "spheres";
  options.steps = {"calibrate"};
  const ProcessResult calibrated = RunProcess(options);
  ASSERT_TRUE(calibrated.status.ok()) << calibrated.status.ToString();
  fs::path spheres;
  for (const auto& entry : fs::recursive_directory_iterator(calibrated.run_dir / "calibrate")) {
    if (entry.path().filename() == "spheres.json") spheres = entry.path();
  }
  ASSERT_FALSE(spheres.empty());
  ASSERT_TRUE(WriteFileAtomic(spheres, R"({"spheres": [{"kind": "mirror", "center_px": "middle"}]})").ok());
  options.steps = {"ps"};
  options.force = true;
  const ProcessResult r = RunProcess(options);
  ASSERT_FALSE(r.status.ok());
  EXPECT_EQ(r.status.code(), StatusCode::kInvalidInput) << r.status.ToString();
  EXPECT_NE(r.status.message().find(spheres.string() + ": not a spheres file of ours"), std::string::npos)
      << r.status.message();
}

TEST_F(ProcessTest, KillNineMidStepThenResume) {
  const fs::path run = Session() / "processed" / "killed";
  const pid_t pid = fork();
  if (pid == 0) {
    const std::string session = Session().string();
    execl(M23_MERGE23D, M23_MERGE23D, "--log-level", "off", "process", session.c_str(), "--run", "killed",
          static_cast<char*>(nullptr));
    _exit(127);
  }
  // Once ps is done, kill it in the middle of align.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(300);
  while (!fs::exists(run / "ps" / "stamp.json") && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  int status = 0;
  ASSERT_TRUE(fs::exists(run / "ps" / "stamp.json")) << "ps did not finish in time";
  ASSERT_EQ(waitpid(pid, &status, WNOHANG), 0) << "the run ended before it could be killed";
  kill(pid, SIGKILL);
  waitpid(pid, &status, 0);
  EXPECT_FALSE(fs::exists(run / "merge" / "stamp.json"));

  ProcessOptions options;
  options.session = Session();
  options.run = "killed";
  const ProcessResult resumed = RunProcess(options);
  ASSERT_TRUE(resumed.status.ok()) << resumed.status.message();
  EXPECT_EQ(Step(resumed, "calibrate").state, "skipped");
  EXPECT_EQ(Step(resumed, "ps").state, "skipped");
  EXPECT_EQ(Step(resumed, "align").state, "done");
  EXPECT_EQ(Step(resumed, "merge").state, "done");
  for (const auto& entry : fs::directory_iterator(run)) {
    EXPECT_EQ(entry.path().filename().string().find(".tmp-"), std::string::npos) << entry.path();
  }
}

}  // namespace
}  // namespace m23
