// The service's pieces without a server: progress lines, request bodies, params as TOML, listen
// addresses, path rules and the SQLite queue across a reopen.
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <filesystem>
#include <fstream>

#include "core/config.h"
#include "service/internal/job_store.h"
#include "service/internal/paths.h"
#include "service/job.h"
#include "service/service.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {
namespace fs = std::filesystem;

TEST(ProgressLine, ParsesTheContractsForm) {
  EXPECT_EQ(ParseProgressLine("progress: step ps 2/5"), (JobProgress{"ps", 2, 5}));
  EXPECT_EQ(ParseProgressLine("progress: step calibrate 1/1"), (JobProgress{"calibrate", 1, 1}));
  for (const char* bad : {"progress: step ps 0/5", "progress: step ps 6/5", "progress: step ps 2/", "progress: step ps",
                          "progress: step ps 2/5 extra", "progress: step ps x/5", "info: progress: step ps 1/2",
                          "progress: step ps 1/2x", ""}) {
    EXPECT_FALSE(ParseProgressLine(bad).has_value()) << bad;
  }
}

TEST(JobRequest, AcceptsSessionStepsAndParams) {
  StatusOr<JobRequest> request =
      ParseJobRequest(R"({"session": "lab/s1", "steps": ["calibrate", "ps"], "params": {"ps": {"method": "l2"}}})");
  ASSERT_TRUE(request.ok()) << request.status().ToString();
  EXPECT_EQ(request->session, "lab/s1");
  EXPECT_EQ(request->steps, (std::vector<std::string>{"calibrate", "ps"}));
  EXPECT_EQ(request->params["ps"]["method"], "l2");
}

TEST(JobRequest, RefusesWhatItDoesNotKnow) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"{not json", "not valid JSON"},
      {"[1]", "expected a JSON object"},
      {R"({"session": "s", "priority": 1})", "unknown field 'priority'"},
      {R"({"steps": ["ps"]})", "missing field 'session'"},
      {R"({"session": 3})", "'session' has the wrong type"},
      {R"({"session": ""})", "'session' is empty"},
      {R"({"session": "s", "steps": "ps"})", "'steps' must be an array"},
      {R"({"session": "s", "steps": ["ps,align"]})", "steps[0]"},
      {R"({"session": "s", "params": [1]})", "'params' must be an object"},
      {R"({"session": "s", "params": {"a": {"b": null}}})", "params.a.b"},
      {R"({"session": "s", "params": {"a": 18446744073709551615}})", "out of TOML's 64-bit range"},
      {R"({"session": "s", "params": {"a": 1e999}})", "not valid JSON"},  // out_of_range (found by tests/fuzz)
      {R"({"session": "s", "params": )" + std::string(40, '[') + std::string(40, ']') + "}", "nested deeper"},
  };
  for (const auto& [body, expected] : cases) {
    StatusOr<JobRequest> request = ParseJobRequest(body);
    ASSERT_FALSE(request.ok()) << body;
    EXPECT_EQ(request.status().code(), StatusCode::kInvalidInput);
    EXPECT_NE(request.status().message().find(expected), std::string::npos) << request.status().message();
  }
}

TEST(ParamsToToml, ReadsBackThroughTheConfigLoader) {
  const Json params = Json::parse(R"({"fake": {"step_ms": 120, "fail_step": "ps", "ignore_sigterm": true,
                                      "weights": [0.5, 2.0]}, "top": "x"})");
  StatusOr<std::string> toml = ParamsToToml(params);
  ASSERT_TRUE(toml.ok()) << toml.status().ToString();
  auto doc = ConfigDocument::FromString(*toml, "<params>");
  ASSERT_TRUE(doc.ok()) << doc.status().ToString() << "\n" << *toml;
  int step_ms = 0;
  std::string fail_step, top;
  bool ignore = false;
  std::vector<double> weights;
  ConfigSection fake = (*doc)->Root().Section("fake");
  fake.Read("step_ms", &step_ms);
  fake.Read("fail_step", &fail_step);
  fake.Read("ignore_sigterm", &ignore);
  fake.Read("weights", &weights);
  (*doc)->Root().Read("top", &top);
  ASSERT_TRUE((*doc)->Finish().ok()) << *toml;
  EXPECT_EQ(step_ms, 120);
  EXPECT_EQ(fail_step, "ps");
  EXPECT_TRUE(ignore);
  EXPECT_EQ(weights, (std::vector<double>{0.5, 2.0}));
  EXPECT_EQ(top, "x");
}

TEST(ListenAddress, ParsesAndKnowsLoopback) {
  StatusOr<ListenAddress> v4 = ParseListenAddress("127.0.0.1:8080");
  ASSERT_TRUE(v4.ok());
  EXPECT_EQ(v4->host, "127.0.0.1");
  EXPECT_EQ(v4->port, 8080);
  StatusOr<ListenAddress> v6 = ParseListenAddress("[::1]:0");
  ASSERT_TRUE(v6.ok());
  EXPECT_EQ(v6->host, "::1");
  EXPECT_EQ(v6->port, 0);
  for (const char* bad : {"8080", "127.0.0.1", ":80", "host:65536", "host:-1", "host:80x"}) {
    EXPECT_FALSE(ParseListenAddress(bad).ok()) << bad;
  }
  for (const char* host : {"127.0.0.1", "127.1.2.3", "::1", "localhost"}) EXPECT_TRUE(IsLoopbackHost(host)) << host;
  for (const char* host : {"0.0.0.0", "192.168.1.4", "::", "example.org", "128.0.0.1"}) {
    EXPECT_FALSE(IsLoopbackHost(host)) << host;
  }
}

TEST(ServiceOptions, CheckNamesTheField) {
  const fs::path root = testing::MakeTempDir("service-options");
  ServiceOptions options;
  options.root = root;
  EXPECT_TRUE(options.Check().ok());
  options.listen = "0.0.0.0:8080";
  EXPECT_EQ(options.Check().message().rfind("token:", 0), 0u) << options.Check().message();
  options.token = "secret";
  EXPECT_TRUE(options.Check().ok());
  options.workers = 0;
  EXPECT_EQ(options.Check().message().rfind("workers:", 0), 0u);
  options.workers = 1;
  options.processor = root / "missing";
  EXPECT_EQ(options.Check().message().rfind("processor:", 0), 0u);
  // On Slurm the processor runs on the nodes: it need not exist here; the Slurm fields are checked.
  options.executor = "slurm";
  EXPECT_TRUE(options.Check().ok()) << options.Check().message();
  options.slurm.memory = "a lot";
  EXPECT_EQ(options.Check().message().rfind("slurm.memory:", 0), 0u) << options.Check().message();
  options.slurm.memory = "";
  options.slurm_poll_ms = 10;
  EXPECT_EQ(options.Check().message().rfind("slurm_poll_ms: expected 100 to 60000, got 10", 0), 0u);
  options.executor = "cloud";
  EXPECT_EQ(options.Check().message(), "executor: expected 'local' or 'slurm', got 'cloud'");
}

// A database written before serve --executor slurm (schema version 1) gains slurm_job_id and keeps
// its jobs; a Slurm job's running attempt is queued again with its Slurm id and cancel request, so
// that the next service follows (and cancels) that Slurm job instead of submitting another.
TEST(JobStore, MigratesVersionOneAndKeepsSlurmJobsAcrossARestart) {
  const fs::path db = testing::MakeTempDir("service-store") / "jobs.sqlite";
  {
    sqlite3* raw = nullptr;
    ASSERT_EQ(sqlite3_open(db.c_str(), &raw), SQLITE_OK);
    const char* v1 =
        "CREATE TABLE jobs (id INTEGER PRIMARY KEY AUTOINCREMENT, session TEXT NOT NULL, session_dir TEXT NOT NULL,"
        " steps TEXT NOT NULL, params TEXT NOT NULL, state TEXT NOT NULL, cancel_requested INTEGER NOT NULL DEFAULT 0,"
        " attempts INTEGER NOT NULL DEFAULT 0, progress_step TEXT NOT NULL DEFAULT '', progress_index INTEGER NOT NULL"
        " DEFAULT 0, progress_count INTEGER NOT NULL DEFAULT 0, run_dir TEXT NOT NULL DEFAULT '', result TEXT NOT NULL"
        " DEFAULT 'null', message TEXT NOT NULL DEFAULT '', exit_code INTEGER, created_time TEXT NOT NULL,"
        " started_time TEXT NOT NULL DEFAULT '', finished_time TEXT NOT NULL DEFAULT '');"
        "INSERT INTO jobs (session, session_dir, steps, params, state, created_time)"
        " VALUES ('old', '/r/old', '[]', '{}', 'succeeded', '2026-01-01T00:00:00Z');"
        "PRAGMA user_version = 1;";
    EXPECT_EQ(sqlite3_exec(raw, v1, nullptr, nullptr, nullptr), SQLITE_OK) << sqlite3_errmsg(raw);
    sqlite3_close(raw);
  }
  int64_t slurm_job = 0, local_job = 0;
  {
    StatusOr<std::unique_ptr<JobStore>> store = JobStore::Open(db);
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    StatusOr<Job> old = (*store)->Get(1);
    ASSERT_TRUE(old.ok()) << old.status().ToString();
    EXPECT_EQ(old->session, "old");
    EXPECT_EQ(old->slurm_job_id, "");
    slurm_job = (*store)->Insert({"s1", {}, Json::object()}, "/r/s1")->id;
    local_job = (*store)->Insert({"s2", {}, Json::object()}, "/r/s2")->id;
    ASSERT_TRUE((*store)->ClaimNext({})->has_value());
    ASSERT_TRUE((*store)->ClaimNext({})->has_value());
    ASSERT_TRUE((*store)->SetSlurmJob(slurm_job, "4711").ok());
    ASSERT_TRUE((*store)->RequestCancel(slurm_job).ok());
    ASSERT_TRUE((*store)->RequestCancel(local_job).ok());
    // The service dies with both running and a cancel requested for each.
  }
  StatusOr<std::unique_ptr<JobStore>> store = JobStore::Open(db);
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  ASSERT_TRUE((*store)->RecoverInterrupted().ok());
  const StatusOr<Job> on_slurm = (*store)->Get(slurm_job);
  EXPECT_EQ(on_slurm->state, JobState::kQueued);  // to be followed and cancelled
  EXPECT_EQ(on_slurm->slurm_job_id, "4711");
  EXPECT_TRUE(on_slurm->cancel_requested);
  EXPECT_EQ((*store)->Get(local_job)->state, JobState::kCancelled);  // its processor died with the service
}

class PathsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    base_ = testing::MakeTempDir("service-paths");
    root_ = fs::canonical(base_) / "root";
    fs::create_directories(root_ / "lab" / "s1" / "processed" / "default");
    std::ofstream(root_ / "lab" / "s1" / "session.json") << "{}";
    fs::create_directories(root_ / "lab" / "empty");
    fs::create_directories(root_ / ".hidden" / "s");
    std::ofstream(root_ / ".hidden" / "s" / "session.json") << "{}";
    fs::create_directories(base_ / "outside");
    std::ofstream(base_ / "outside" / "session.json") << "{}";
    fs::create_directory_symlink(base_ / "outside", root_ / "escape");
  }
  fs::path base_, root_;
};

TEST_F(PathsTest, SessionsStayUnderTheRoot) {
  StatusOr<fs::path> ok = ResolveSessionDir(root_, "lab/s1/");
  ASSERT_TRUE(ok.ok()) << ok.status().ToString();
  EXPECT_EQ(*ok, root_ / "lab" / "s1");
  EXPECT_EQ(ResolveSessionDir(root_, "/etc").status().code(), StatusCode::kInvalidInput);
  EXPECT_EQ(ResolveSessionDir(root_, "../outside").status().code(), StatusCode::kInvalidInput);
  EXPECT_EQ(ResolveSessionDir(root_, "lab/../lab/s1").status().code(), StatusCode::kInvalidInput);
  EXPECT_EQ(ResolveSessionDir(root_, "escape").status().code(), StatusCode::kPermission);
  EXPECT_EQ(ResolveSessionDir(root_, "lab/empty").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(ResolveSessionDir(root_, "lab/none").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(ListSessions(root_), (std::vector<std::string>{"lab/s1"}));
}

TEST_F(PathsTest, ArtifactsStayInTheRunFolder) {
  const fs::path run_dir = root_ / "lab" / "s1" / "processed" / "default";
  std::ofstream(run_dir / "a.txt") << "abc";
  fs::create_directories(run_dir / "sub");
  std::ofstream(run_dir / "sub" / "b.txt") << "de";
  fs::create_symlink(root_ / "lab" / "s1" / "session.json", run_dir / "leak.json");
  fs::create_symlink(run_dir / "a.txt", run_dir / "alias.txt");
  const std::vector<Artifact> listed = ListArtifacts(run_dir);
  ASSERT_EQ(listed.size(), 2u);
  EXPECT_EQ(listed[0].path, "a.txt");
  EXPECT_EQ(listed[0].size_bytes, 3u);
  EXPECT_EQ(listed[1].path, "sub/b.txt");
  EXPECT_TRUE(ResolveArtifact(run_dir, "sub/b.txt").ok());
  EXPECT_TRUE(ResolveArtifact(run_dir, "alias.txt").ok());  // a symlink that stays inside
  EXPECT_EQ(ResolveArtifact(run_dir, "../session.json").status().code(), StatusCode::kPermission);
  EXPECT_EQ(ResolveArtifact(run_dir, "/etc/passwd").status().code(), StatusCode::kPermission);
  EXPECT_EQ(ResolveArtifact(run_dir, "leak.json").status().code(), StatusCode::kPermission);
  EXPECT_EQ(ResolveArtifact(run_dir, "sub").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(ResolveArtifact(run_dir, "none.txt").status().code(), StatusCode::kNotFound);
}

TEST(JobStore, KeepsJobsAcrossAReopen) {
  const fs::path db = testing::MakeTempDir("service-store") / "jobs.sqlite";
  int64_t first = 0, second = 0;
  {
    StatusOr<std::unique_ptr<JobStore>> store = JobStore::Open(db);
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    StatusOr<Job> a = (*store)->Insert({"s1", {"ps"}, {{"x", 1}}}, "/r/s1");
    StatusOr<Job> b = (*store)->Insert({"s1", {}, Json::object()}, "/r/s1");
    StatusOr<Job> c = (*store)->Insert({"s2", {}, Json::object()}, "/r/s2");
    ASSERT_TRUE(a.ok() && b.ok() && c.ok());
    first = a->id;
    second = b->id;
    EXPECT_LT(a->id, b->id);
    EXPECT_EQ(a->state, JobState::kQueued);
    // One job per session: with s1 busy, the next claim is s2's job.
    StatusOr<std::optional<Job>> claimed = (*store)->ClaimNext({});
    ASSERT_TRUE(claimed.ok() && claimed->has_value());
    EXPECT_EQ((*claimed)->id, a->id);
    EXPECT_EQ((*claimed)->attempts, 1);
    claimed = (*store)->ClaimNext({"/r/s1"});
    ASSERT_TRUE(claimed.ok() && claimed->has_value());
    EXPECT_EQ((*claimed)->id, c->id);
    ASSERT_TRUE((*store)->SetProgress(a->id, {"ps", 1, 2}).ok());
    ASSERT_TRUE((*store)->Finish(c->id, JobState::kSucceeded, "", 0, {{"status", "ok"}}).ok());
    // The service "dies" here with job a running.
  }
  StatusOr<std::unique_ptr<JobStore>> store = JobStore::Open(db);
  ASSERT_TRUE(store.ok());
  StatusOr<int> requeued = (*store)->RecoverInterrupted();
  ASSERT_TRUE(requeued.ok());
  EXPECT_EQ(*requeued, 1);
  StatusOr<Job> a = (*store)->Get(first);
  ASSERT_TRUE(a.ok());
  EXPECT_EQ(a->state, JobState::kQueued);
  EXPECT_EQ(a->steps, (std::vector<std::string>{"ps"}));
  EXPECT_EQ(a->params["x"], 1);
  StatusOr<std::vector<Job>> all = (*store)->List();
  ASSERT_TRUE(all.ok());
  ASSERT_EQ(all->size(), 3u);
  EXPECT_EQ(all->back().id, first);  // newest first
  EXPECT_EQ(all->front().state, JobState::kSucceeded);
  EXPECT_EQ(all->front().exit_code, 0);
  // Cancelling: a queued job at once, a finished one not at all.
  StatusOr<Job> b = (*store)->RequestCancel(second);
  ASSERT_TRUE(b.ok());
  EXPECT_EQ(b->state, JobState::kCancelled);
  EXPECT_EQ((*store)->Get(9999).status().code(), StatusCode::kNotFound);
}

}  // namespace
}  // namespace m23
