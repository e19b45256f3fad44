// `merge23d serve --executor slurm` on a private single-node Slurm cluster the test starts
// (tests/testing/slurm_cluster.h), with the fake processor as each job's command: a job succeeds
// with its progress and result; a running job is cancelled and its processes are gone; a service
// killed with -9 while a job runs is restarted, re-attaches to the same Slurm job, and the job
// completes once (one processor run, one Slurm job).
#include <fstream>

#include "tests/service/server_fixture.h"
#include "tests/testing/slurm_cluster.h"

namespace m23 {
namespace {

class SlurmServerTest : public ServerTest {
 protected:
  static void SetUpTestSuite() {
    cluster_dir_ = new fs::path(testing::MakeTempDir("service-slurm"));
    std::string why;
    cluster_ = testing::SlurmCluster::Start(*cluster_dir_, 2, &why).release();
    if (!cluster_) why_ = new std::string(why);
  }
  static void TearDownTestSuite() {
    delete cluster_;
    cluster_ = nullptr;
  }
  void SetUp() override {
    if (!cluster_) GTEST_SKIP() << "no test Slurm cluster: " << *why_;
    ServerTest::SetUp();
  }
  ServiceOptions Options() const override {
    ServiceOptions options = ServerTest::Options();
    options.executor = "slurm";
    options.slurm.partition = testing::SlurmCluster::kPartition;
    options.slurm.cpus_per_task = 1;
    options.slurm_poll_ms = 200;
    return options;
  }
  // Finished Slurm jobs the cluster logged (jobcomp/filetxt) for service job `id`, which the tests
  // of this suite (each a new service, ids from 1) share: those submitted since `first_slurm_id`.
  static int CompletedSlurmJobs(int64_t id, const Json& first_slurm_id) {
    std::ifstream in(*cluster_dir_ / "jobcomp.txt");
    const int first = std::stoi(first_slurm_id.get<std::string>());
    int n = 0;
    for (std::string line; std::getline(in, line);) {
      int slurm_id = 0;
      if (std::sscanf(line.c_str(), "JobId=%d ", &slurm_id) == 1 && slurm_id >= first &&
          line.find(" Name=merge23d-serve-" + std::to_string(id) + " ") != std::string::npos) {
        ++n;
      }
    }
    return n;
  }
  // CompletedSlurmJobs once slurmctld has logged the job: the service may see the job's result
  // (the batch script's last act) a moment before slurmctld records that the job ended.
  static int CompletedSlurmJobsLogged(int64_t id, const Json& first_slurm_id, double seconds = 30) {
    const Clock::time_point start = Clock::now();
    int n = CompletedSlurmJobs(id, first_slurm_id);
    while (n == 0 && SecondsSince(start) < seconds) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      n = CompletedSlurmJobs(id, first_slurm_id);
    }
    return n;
  }

  static fs::path* cluster_dir_;
  static testing::SlurmCluster* cluster_;
  static std::string* why_;
};
fs::path* SlurmServerTest::cluster_dir_ = nullptr;
testing::SlurmCluster* SlurmServerTest::cluster_ = nullptr;
std::string* SlurmServerTest::why_ = nullptr;

TEST_F(SlurmServerTest, JobSucceedsAsASlurmJob) {
  StartService(Options());
  const Clock::time_point start = Clock::now();
  const int64_t id = SubmitOk({{"session", "lab/s1"}, {"steps", {"calibrate", "ps"}}, {"params", Params(200)}});
  const Json running = WaitFor(
      id, [](const Json& j) { return j["state"] == "running" && j["slurm_job_id"].is_string(); }, 30);
  const Json job = WaitForState(id, "succeeded", 60);
  std::printf("submit -> succeeded on Slurm: %.3f s (2 steps of 200 ms)\n", SecondsSince(start));
  EXPECT_EQ(job["slurm_job_id"], running["slurm_job_id"]);
  EXPECT_EQ(job["attempts"], 1);
  EXPECT_EQ(job["exit_code"], 0);
  EXPECT_EQ(job["metrics"]["steps_run"], 2);
  EXPECT_EQ(job["progress"]["index"], 2);  // read from the log the node appended to
  EXPECT_EQ(job["progress"]["count"], 2);
  EXPECT_EQ(job["run_dir"], (root_ / "lab" / "s1" / "processed" / "default").string());
  EXPECT_NE(job["log_tail"].dump().find("progress: step ps 2/2"), std::string::npos) << job.dump(2);
  EXPECT_EQ(Runs("lab/s1").size(), 1u);
  EXPECT_EQ(CompletedSlurmJobsLogged(id, job["slurm_job_id"]), 1);
}

TEST_F(SlurmServerTest, CancelEndsTheSlurmJobAndItsProcesses) {
  StartService(Options());
  const int64_t id = SubmitOk({{"session", "lab/s2"}, {"steps", {"long"}}, {"params", Params(60000)}});
  const auto [job, pid, seconds] = CancelRunning(id, 30);
  std::printf("cancel of a running Slurm job: %.3f s to cancelled\n", seconds);
  const Clock::time_point start = Clock::now();
  EXPECT_NE(job["message"].get<std::string>().find("CANCELLED"), std::string::npos) << job.dump(2);
  while (!ProcessGone(pid) && SecondsSince(start) < 10) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_TRUE(ProcessGone(pid));
  const auto runs = Runs("lab/s2");
  ASSERT_EQ(runs.size(), 1u);
  EXPECT_EQ(runs[0][2], 0);  // it never reached its end
}

TEST_F(SlurmServerTest, KilledServiceReattachesAndTheJobCompletesOnce) {
  const pid_t server = StartServiceInChild();
  const int64_t id = SubmitOk({{"session", "lab/s3"}, {"steps", {"a", "b", "c"}}, {"params", Params(1500)}});
  const Json running = WaitFor(
      id, [](const Json& j) { return j["progress"]["index"] == 1 && j["slurm_job_id"].is_string(); }, 30);
  const Clock::time_point start = Clock::now();
  ASSERT_EQ(::kill(server, SIGKILL), 0);
  int status = 0;
  ASSERT_EQ(::waitpid(server, &status, 0), server);
  // The Slurm job does not belong to the service's process tree: it goes on.
  EXPECT_FALSE(ProcessGone(ProcessorPid(running)));
  StartService(Options());
  const Json job = WaitForState(id, "succeeded", 60);
  std::printf("kill -9 of the service, restart: the Slurm job followed to success %.3f s later\n", SecondsSince(start));
  EXPECT_EQ(job["slurm_job_id"], running["slurm_job_id"]);  // the same Slurm job, not a second one
  EXPECT_EQ(job["attempts"], 2);                            // the restarted service's attempt attached
  EXPECT_EQ(job["metrics"]["steps_run"], 3);                // one run did all three steps
  const auto runs = Runs("lab/s3");
  ASSERT_EQ(runs.size(), 1u);
  EXPECT_GT(runs[0][2], 0);
  EXPECT_EQ(CompletedSlurmJobsLogged(id, running["slurm_job_id"]), 1);
}

}  // namespace
}  // namespace m23
