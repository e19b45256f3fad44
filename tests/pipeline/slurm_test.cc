// `merge23d process --all ROOT --slurm` on a private single-node Slurm cluster started by the test
// (tests/testing/slurm_cluster.h): four captured virtual sessions (hard links of one) and a corrupt
// one, against the local --all on a copy of the same folder: the same summary table and the same
// meshes; the corrupt session's task fails with its message while the others complete; a second
// run submits nothing; --status reports each task.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cstdlib>
#include <regex>
#include <sstream>

#include "capture/capture_job.h"
#include "core/file_util.h"
#include "core/hash.h"
#include "tests/testing/slurm_cluster.h"
#include "tests/testing/testing.h"
#include "tests/testing/virtual_rig.h"

namespace m23 {
namespace {

namespace fs = std::filesystem;

const std::string kRig = testing::ProcessingTestRig();

// Runs a shell command, stdout and stderr into `out`; its exit status.
int Shell(const std::string& command, std::string* out) {
  const fs::path log = testing::MakeTempDir("shell") / "out.txt";
  const int status = std::system((command + " > " + log.string() + " 2>&1").c_str());
  const StatusOr<std::string> text = ReadTextFile(log);
  *out = text.ok() ? *text : text.status().message();
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128;
}

// The summary table without its time column and with `root` cut from each session path.
std::string TableWithoutTimes(const std::string& text, const fs::path& root) {
  std::string out;
  const std::regex row(R"(^(\S+)\s+[0-9.]+\s+(.*)$)");
  std::istringstream lines(text);
  for (std::string line; std::getline(lines, line);) {
    std::smatch m;
    if (!std::regex_match(line, m, row) || m[1].str().rfind(root.string(), 0) != 0) continue;
    std::string rest = m[2].str();
    for (size_t at; (at = rest.find(root.string())) != std::string::npos;)
      rest.replace(at, root.string().size(), "ROOT");
    out += m[1].str().substr(root.string().size()) + " | " + rest + "\n";
  }
  return out;
}

class SlurmBatchTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(testing::MakeTempDir("slurm"));
    std::string why;
    cluster_ = testing::SlurmCluster::Start(*dir_ / "cluster", 2, &why).release();
    if (!cluster_) {
      *why_ = why;
      return;
    }
    setenv("XDG_STATE_HOME", (*dir_ / "state").c_str(), 1);  // the batch index, for --status
    ASSERT_TRUE(WriteFileAtomic(*dir_ / "rig.toml", kRig).ok());
    CaptureJobOptions job;
    job.rig_file = *dir_ / "rig.toml";
    job.session_dir = *dir_ / "captured";
    job.render_executable = M23_MERGE23D;
    job.install_signals = false;
    const CaptureSessionResult capture = RunCaptureJob(job);
    ASSERT_TRUE(capture.usable()) << capture.message;
  }
  static void TearDownTestSuite() {
    delete cluster_;
    cluster_ = nullptr;
  }
  void SetUp() override {
    if (!cluster_) GTEST_SKIP() << "no test Slurm cluster: " << *why_;
  }
  // ROOT with sessions s0..s3 (hard links of the captured one) and `corrupt` (session.json not JSON).
  static fs::path MakeRoot(const std::string& name) {
    const fs::path root = *dir_ / name;
    std::string out;
    for (int i = 0; i < 4; ++i) {
      const fs::path s = root / ("s" + std::to_string(i));
      fs::create_directories(s.parent_path());
      EXPECT_EQ(Shell("cp -al " + (*dir_ / "captured").string() + " " + s.string(), &out), 0) << out;
    }
    EXPECT_EQ(Shell("cp -a " + (*dir_ / "captured").string() + " " + (root / "corrupt").string(), &out), 0) << out;
    EXPECT_TRUE(WriteFileAtomic(root / "corrupt" / "session.json", "{ this is not JSON").ok());
    return root;
  }
  static std::string Merge23d() { return std::string(M23_MERGE23D) + " --log-level warn process "; }

  static fs::path* dir_;
  static std::string* why_;
  static testing::SlurmCluster* cluster_;
};
fs::path* SlurmBatchTest::dir_ = nullptr;
std::string* SlurmBatchTest::why_ = new std::string;
testing::SlurmCluster* SlurmBatchTest::cluster_ = nullptr;

TEST_F(SlurmBatchTest, ArrayRunMatchesTheLocalRunThenSubmitsNothing) {
  const fs::path on_slurm = MakeRoot("on-slurm"), here = MakeRoot("here");
  std::string slurm_out, local_out;
  // Both fail overall (the corrupt session), exit status 1, with every other session done.
  EXPECT_EQ(Shell(Merge23d() + "--all " + on_slurm.string() + " --slurm --wait --slurm-cpus 1 --slurm-partition " +
                      testing::SlurmCluster::kPartition,
                  &slurm_out),
            1)
      << slurm_out;
  EXPECT_EQ(Shell(Merge23d() + "--all " + here.string() + " --jobs 2", &local_out), 1) << local_out;

  const std::string slurm_table = TableWithoutTimes(slurm_out, on_slurm);
  const std::string local_table = TableWithoutTimes(local_out, here);
  EXPECT_EQ(slurm_table, local_table) << "on Slurm:\n" << slurm_out << "\nhere:\n" << local_out;
  // Four sessions ok with their key numbers, the corrupt one failed with the reason.
  EXPECT_EQ(std::count(slurm_table.begin(), slurm_table.end(), '\n'), 5) << slurm_out;
  for (int i = 0; i < 4; ++i) {
    EXPECT_NE(slurm_table.find("/s" + std::to_string(i) + " | rms x"), std::string::npos) << slurm_table;
  }
  EXPECT_NE(slurm_table.find("/corrupt |"), std::string::npos) << slurm_table;
  EXPECT_NE(slurm_table.find("failed: "), std::string::npos) << slurm_table;
  EXPECT_NE(slurm_table.find("session.json"), std::string::npos) << slurm_table;
  EXPECT_NE(slurm_out.find("1 of 5 sessions failed"), std::string::npos) << slurm_out;

  // The same outputs: each session's enhanced mesh byte for byte as the local run made it.
  for (int i = 0; i < 4; ++i) {
    const fs::path mesh = fs::path("s" + std::to_string(i)) / "processed/default/merge/enhanced.ply";
    ASSERT_TRUE(fs::exists(on_slurm / mesh)) << mesh;
    const StatusOr<std::string> a = Sha256OfFile(on_slurm / mesh), b = Sha256OfFile(here / mesh);
    ASSERT_TRUE(a.ok() && b.ok()) << mesh;
    EXPECT_EQ(*a, *b) << mesh;
  }

  // --status: each task, by the job id the run printed.
  std::smatch id;
  ASSERT_TRUE(std::regex_search(slurm_out, id, std::regex("submitted Slurm job ([0-9]+): 5 sessions"))) << slurm_out;
  std::string status_out;
  EXPECT_EQ(Shell(Merge23d() + "--status " + id[1].str(), &status_out), 0) << status_out;
  EXPECT_NE(status_out.find("5 tasks, 0 queued, 0 running, 5 finished"), std::string::npos) << status_out;
  EXPECT_NE(status_out.find((on_slurm / "s3").string() + "  ok"), std::string::npos) << status_out;

  // Once the corrupt session is gone, everything is up to date: nothing is submitted, the table is the same.
  fs::remove_all(on_slurm / "corrupt");
  std::string again;
  EXPECT_EQ(Shell(Merge23d() + "--all " + on_slurm.string() + " --slurm --wait", &again), 0) << again;
  EXPECT_NE(again.find("every session is up to date; nothing submitted"), std::string::npos) << again;
  std::string expected = local_table;
  expected.erase(expected.find("/corrupt |"),
                 expected.find('\n', expected.find("/corrupt |")) + 1 - expected.find("/corrupt |"));
  EXPECT_EQ(TableWithoutTimes(again, on_slurm), expected) << again;
  int batches = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(on_slurm / ".slurm")) ++batches;
  EXPECT_EQ(batches, 1);
}

TEST_F(SlurmBatchTest, RefusedSubmissionsAreNamed) {
  const fs::path root = *dir_ / "refused";
  std::string out;
  fs::create_directories(root);
  ASSERT_EQ(Shell("cp -al " + (*dir_ / "captured").string() + " " + (root / "s0").string(), &out), 0) << out;
  // A partition the cluster does not have: sbatch's own words.
  EXPECT_EQ(Shell(Merge23d() + "--all " + root.string() + " --slurm --slurm-partition nosuch", &out), 1) << out;
  EXPECT_NE(out.find("sbatch refused the job"), std::string::npos) << out;
  EXPECT_NE(out.find("nosuch"), std::string::npos) << out;
  // A malformed option, named by its field before anything is submitted (exit status 2: bad input).
  EXPECT_EQ(Shell(Merge23d() + "--all " + root.string() + " --slurm --slurm-mem lots", &out), 2) << out;
  EXPECT_NE(out.find("slurm.memory: expected a size such as 8G"), std::string::npos) << out;
  // --status of a job no batch knows.
  EXPECT_EQ(Shell(Merge23d() + "--status 99999 --all " + root.string(), &out), 2) << out;
  EXPECT_NE(out.find("no batch of Slurm job 99999"), std::string::npos) << out;
}

}  // namespace
}  // namespace m23
