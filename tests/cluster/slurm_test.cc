// The Slurm client's parts that need no cluster: scontrol's records (as Slurm 22.05 prints them,
// an array's pending tasks folded into one record) and the sbatch options' checks.
#include "cluster/slurm.h"

#include <gtest/gtest.h>

namespace m23 {
namespace {

// Records as `scontrol show job -o 5` printed them for `sbatch --array=0-4%2` (shortened).
const char* kArray =
    "JobId=5 ArrayJobId=5 ArrayTaskId=2-4%2 ArrayTaskThrottle=2 JobName=wrap JobState=PENDING "
    "Reason=JobArrayTaskLimit Dependency=(null) ExitCode=0:0 StdOut=/tmp/out/h-4294967294.log\n"
    "JobId=7 ArrayJobId=5 ArrayTaskId=1 JobName=wrap JobState=RUNNING Reason=None ExitCode=0:0\n"
    "JobId=6 ArrayJobId=5 ArrayTaskId=0 JobName=wrap JobState=FAILED Reason=NonZeroExitCode ExitCode=1:0\n";

TEST(ScontrolRecords, ArrayTasksOneEachWithTheirStates) {
  const auto tasks = ParseScontrolJobs(kArray);
  ASSERT_TRUE(tasks.ok()) << tasks.status().ToString();
  ASSERT_EQ(tasks->size(), 5u);
  for (int i = 0; i < 5; ++i) EXPECT_EQ((*tasks)[i].array_index, i);
  EXPECT_EQ((*tasks)[0].state, "FAILED");
  EXPECT_EQ((*tasks)[0].exit_code, "1:0");
  EXPECT_FALSE((*tasks)[0].active());
  EXPECT_EQ((*tasks)[1].state, "RUNNING");
  EXPECT_TRUE((*tasks)[1].active());
  for (int i = 2; i < 5; ++i) {
    EXPECT_EQ((*tasks)[i].state, "PENDING");
    EXPECT_EQ((*tasks)[i].reason, "JobArrayTaskLimit");
    EXPECT_EQ((*tasks)[i].job_id, "5");
    EXPECT_TRUE((*tasks)[i].active());
  }
}

TEST(ScontrolRecords, ListsStepsAndPlainJobs) {
  const auto tasks = ParseScontrolJobs(
      "JobId=9 ArrayJobId=9 ArrayTaskId=1,4-8:2 JobState=PENDING Reason=Priority\n"
      "\n"
      "JobId=12 JobName=one JobState=COMPLETED Reason=None ExitCode=0:0\n");
  ASSERT_TRUE(tasks.ok()) << tasks.status().ToString();
  ASSERT_EQ(tasks->size(), 5u);
  EXPECT_EQ((*tasks)[0].array_index, -1);  // the plain job
  EXPECT_EQ((*tasks)[0].job_id, "12");
  EXPECT_EQ((*tasks)[1].array_index, 1);
  EXPECT_EQ((*tasks)[2].array_index, 4);
  EXPECT_EQ((*tasks)[3].array_index, 6);
  EXPECT_EQ((*tasks)[4].array_index, 8);
}

TEST(ScontrolRecords, MalformedRecordsAreNamed) {
  auto bad = ParseScontrolJobs("JobId=5 JobState=PENDING\nslurm_load_jobs error: something\n");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("line 2 has no JobId or JobState"), std::string::npos)
      << bad.status().message();
  bad = ParseScontrolJobs("JobId=5 ArrayTaskId=4-2 JobState=PENDING\n");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("ArrayTaskId '4-2'"), std::string::npos) << bad.status().message();
}

TEST(SlurmOptions, ChecksNameTheField) {
  SlurmOptions good;
  good.time_limit = "1-12:00:00";
  good.memory = "16000M";
  good.command = "/opt/merge23d/bin/merge23d";
  EXPECT_TRUE(good.Check().ok()) << good.Check().ToString();
  const std::vector<std::string> args = good.SbatchArgs();
  EXPECT_EQ(args, (std::vector<std::string>{"--time=1-12:00:00", "--cpus-per-task=2", "--mem=16000M"}));

  struct Case {
    std::function<void(SlurmOptions*)> change;
    std::string expected;
  };
  const std::vector<Case> cases = {
      {[](SlurmOptions* o) { o->cpus_per_task = 0; }, "slurm.cpus_per_task: must be in [1, 1024], got 0"},
      {[](SlurmOptions* o) { o->time_limit = "an hour"; }, "slurm.time_limit: expected minutes"},
      {[](SlurmOptions* o) { o->memory = "8 GB"; }, "slurm.memory: expected a size such as 8G"},
      {[](SlurmOptions* o) { o->command = "bin/merge23d"; }, "slurm.command: expected an absolute path"},
      {[](SlurmOptions* o) { o->extra_args = {""}; }, "slurm.extra_args: expected one sbatch argument"},
      {[](SlurmOptions* o) { o->max_running = -1; }, "slurm.max_running: must be in [0, 100000], got -1"},
  };
  for (const Case& c : cases) {
    SlurmOptions o;
    c.change(&o);
    const Status s = o.Check();
    EXPECT_EQ(s.code(), StatusCode::kInvalidInput) << c.expected;
    EXPECT_NE(s.message().find(c.expected), std::string::npos) << s.message();
  }
}

TEST(SlurmCommands, NoSlurmOnPathIsNamed) {
  const char* path = std::getenv("PATH");
  const std::string saved = path ? path : "";
  setenv("PATH", "/nonexistent", 1);
  const auto client = MakeSlurmCommands(5000);
  const auto submitted = client->Submit({}, "/tmp/x.sh");
  setenv("PATH", saved.c_str(), 1);
  ASSERT_FALSE(submitted.ok());
  EXPECT_EQ(submitted.status().code(), StatusCode::kNotFound);
  EXPECT_NE(submitted.status().message().find("sbatch is not on PATH: this is not a Slurm submit host"),
            std::string::npos)
      << submitted.status().message();
}

}  // namespace
}  // namespace m23
