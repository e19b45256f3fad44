// `merge23d serve` against a real server on a loopback port the OS chooses, with a fake
// processor (fake_processor.cc) that obeys the processor contract: submit and poll, artifacts,
// cancel (running, running and deaf to SIGTERM, queued), restarts (graceful and kill -9), one job
// per session, the bounded pool, and the bad requests with their statuses.
#include "tests/service/server_fixture.h"

namespace m23 {
namespace {

TEST_F(ServerTest, SubmitPollAndDownloadArtifacts) {
  StartService(Options());
  const Clock::time_point start = Clock::now();
  const int64_t id = SubmitOk({{"session", "lab/s1"}, {"steps", {"calibrate", "ps"}}, {"params", Params(50)}});
  const Json job = WaitForState(id, "succeeded");
  std::printf("submit -> succeeded: %.3f s (2 steps of 50 ms)\n", SecondsSince(start));
  EXPECT_EQ(job["session"], "lab/s1");
  EXPECT_EQ(job["attempts"], 1);
  EXPECT_EQ(job["exit_code"], 0);
  EXPECT_EQ(job["metrics"]["steps_run"], 2);
  EXPECT_EQ(job["metrics"]["steps_skipped"], 0);
  EXPECT_EQ(job["progress"]["step"], "ps");
  EXPECT_EQ(job["progress"]["index"], 2);
  EXPECT_EQ(job["progress"]["count"], 2);
  EXPECT_DOUBLE_EQ(job["progress"]["fraction"].get<double>(), 1.0);
  const fs::path run_dir = root_ / "lab" / "s1" / "processed" / "default";
  EXPECT_EQ(job["run_dir"], run_dir.string());
  const std::string log = job["log_tail"].dump();
  EXPECT_NE(log.find("progress: step ps 2/2"), std::string::npos) << log;
  EXPECT_NE(log.find("--steps calibrate,ps --config"), std::string::npos) << log;

  const auto [status, listing] = GetJson("/jobs/" + std::to_string(id) + "/artifacts");
  ASSERT_EQ(status, 200);
  std::map<std::string, uint64_t> files;
  for (const Json& f : listing["artifacts"]) files[f["path"]] = f["size_bytes"];
  EXPECT_TRUE(files.contains("calibrate.txt") && files.contains("ps.txt") && files.contains("metrics.json") &&
              files.contains("steps/ps.done"))
      << listing.dump();
  httplib::Result res = client_->Get(("/jobs/" + std::to_string(id) + "/artifacts/ps.txt").c_str());
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  StatusOr<std::string> expected = ReadTextFile(run_dir / "ps.txt");
  ASSERT_TRUE(expected.ok());
  EXPECT_EQ(res->body, *expected);
  EXPECT_EQ(res->body, "output of ps for s1\n");
  EXPECT_EQ(res->body.size(), files["ps.txt"]);
  res = client_->Get(("/jobs/" + std::to_string(id) + "/artifacts/steps/ps.done").c_str());
  ASSERT_TRUE(res);
  EXPECT_EQ(res->body, "done\n");

  // The list, the sessions and the status page.
  const auto [list_status, list] = GetJson("/jobs");
  EXPECT_EQ(list_status, 200);
  ASSERT_EQ(list["jobs"].size(), 1u);
  EXPECT_EQ(list["jobs"][0]["id"], id);
  const auto [sessions_status, sessions] = GetJson("/sessions");
  EXPECT_EQ(sessions_status, 200);
  EXPECT_EQ(sessions["sessions"], Json({"lab/s1", "lab/s2", "lab/s3", "lab/s4"})) << sessions.dump();
  // The status page is static (its script reads the API above), with no inline script allowed.
  res = client_->Get("/");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  EXPECT_EQ(res->get_header_value("Content-Type"), "text/html; charset=utf-8");
  EXPECT_NE(res->body.find("<script src=\"/ui/status.js\""), std::string::npos) << res->body;
  EXPECT_EQ(res->body.find("lab/s1"), std::string::npos) << "the page itself holds no data";
  EXPECT_NE(res->get_header_value("Content-Security-Policy").find("script-src 'self'"), std::string::npos);
  for (const char* file : {"/ui/status.js", "/ui/status.css"}) {
    res = client_->Get(file);
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 200) << file;
    EXPECT_GT(res->body.size(), 500u) << file;
  }
  EXPECT_EQ(client_->Get("/ui/nothing.js")->status, 404);
  EXPECT_EQ(GetJson("/ui/info").second, Json({{"token_required", false}}));
  const auto [info_status, info] = GetJson("/info");
  EXPECT_EQ(info_status, 200);
  EXPECT_EQ(info["workers"], 1) << info.dump();
  EXPECT_EQ(info["executor"], "local");
}

TEST_F(ServerTest, FailingProcessorFailsTheJob) {
  StartService(Options());
  const int64_t id = SubmitOk({{"session", "lab/s1"}, {"params", Params(20, {{"fail_step", "ps"}})}});
  const Json job = WaitForState(id, "failed");
  EXPECT_EQ(job["exit_code"], 1);
  EXPECT_NE(job["message"].get<std::string>().find("exited with status 1"), std::string::npos) << job.dump();
  EXPECT_NE(job["message"].get<std::string>().find("step ps failed"), std::string::npos) << job.dump();
  EXPECT_NE(job["log_tail"].dump().find("failed (as the config asked)"), std::string::npos);
  // Finished jobs cannot be cancelled.
  httplib::Result res = client_->Delete(("/jobs/" + std::to_string(id)).c_str());
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 409);
}

TEST_F(ServerTest, CancelRunningJob) {
  StartService(Options());
  const int64_t id = SubmitOk({{"session", "lab/s1"}, {"steps", {"long"}}, {"params", Params(20000)}});
  const auto [job, pid, seconds] = CancelRunning(id);
  std::printf("cancel of a running job: %.3f s to cancelled\n", seconds);
  EXPECT_LT(seconds, 1.5);  // SIGTERM did it, not the 2 s grace's SIGKILL
  EXPECT_TRUE(ProcessGone(pid));
  EXPECT_NE(job["message"].get<std::string>().find("signal 15"), std::string::npos) << job.dump();
  EXPECT_EQ(job["cancel_requested"], false);
}

TEST_F(ServerTest, CancelEscalatesToSigkill) {
  ServiceOptions options = Options();
  options.cancel_grace_ms = 300;
  StartService(options);
  const int64_t id =
      SubmitOk({{"session", "lab/s1"}, {"steps", {"long"}}, {"params", Params(20000, {{"ignore_sigterm", true}})}});
  const pid_t pid = ProcessorPid(WaitFor(id, [](const Json& j) { return ProcessorPid(j) > 0; }));
  const Clock::time_point start = Clock::now();
  ASSERT_TRUE(client_->Delete(("/jobs/" + std::to_string(id)).c_str()));
  const Json job = WaitForState(id, "cancelled");
  const double seconds = SecondsSince(start);
  std::printf("cancel of a job that ignores SIGTERM: %.3f s (grace 0.3 s)\n", seconds);
  EXPECT_GE(seconds, 0.3);
  EXPECT_LT(seconds, 2.0);
  EXPECT_TRUE(ProcessGone(pid));
  EXPECT_NE(job["message"].get<std::string>().find("signal 9"), std::string::npos) << job.dump();
}

TEST_F(ServerTest, CancelQueuedJobNeverRuns) {
  StartService(Options());  // one worker
  const int64_t first = SubmitOk({{"session", "lab/s1"}, {"steps", {"long"}}, {"params", Params(20000)}});
  const int64_t second = SubmitOk({{"session", "lab/s2"}, {"params", Params(20)}});
  WaitForState(first, "running");
  httplib::Result res = client_->Delete(("/jobs/" + std::to_string(second)).c_str());
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  EXPECT_EQ(Json::parse(res->body)["state"], "cancelled");
  ASSERT_TRUE(client_->Delete(("/jobs/" + std::to_string(first)).c_str()));
  WaitForState(first, "cancelled");
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // a worker is free now
  const Json job = GetJob(second);
  EXPECT_EQ(job["state"], "cancelled");
  EXPECT_EQ(job["attempts"], 0);
  EXPECT_TRUE(Runs("lab/s2").empty());
}

TEST_F(ServerTest, GracefulRestartRerunsTheRunningJob) {
  StartService(Options());
  const auto [first, second, processor] = SubmitRunningAndQueued();
  const Clock::time_point start = Clock::now();
  service_->Stop();
  service_.reset();
  std::printf("graceful stop with a job running: %.3f s\n", SecondsSince(start));
  EXPECT_TRUE(ProcessGone(processor));
  ExpectBothCompleteAfterRestart(first, second, start);
}

TEST_F(ServerTest, KilledServiceLosesNoJob) {
  // The first service runs in a child process that is killed with SIGKILL mid-job.
  const pid_t server = StartServiceInChild();
  const auto [first, second, processor] = SubmitRunningAndQueued();
  ASSERT_GT(processor, 0);
  const Clock::time_point start = Clock::now();
  ASSERT_EQ(::kill(server, SIGKILL), 0);
  int status = 0;
  ASSERT_EQ(::waitpid(server, &status, 0), server);
  // The orphaned processor gets SIGTERM (PR_SET_PDEATHSIG) and is gone before a new service runs.
  while (!ProcessGone(processor) && SecondsSince(start) < 2) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  EXPECT_TRUE(ProcessGone(processor));
  std::printf("kill -9 of the service: its processor gone after %.3f s\n", SecondsSince(start));
  ExpectBothCompleteAfterRestart(first, second, start);
}

TEST_F(ServerTest, OneJobPerSessionAndABoundedPool) {
  ServiceOptions options = Options();
  options.workers = 2;
  StartService(options);
  const Json steps = {"a", "b"};
  std::vector<int64_t> ids;
  const Clock::time_point start = Clock::now();
  // Two jobs of s1, then one each of s2, s3, s4: five jobs, two workers.
  for (const char* session : {"lab/s1", "lab/s1", "lab/s2", "lab/s3", "lab/s4"}) {
    ids.push_back(SubmitOk({{"session", session}, {"steps", steps}, {"params", Params(100)}}));
  }
  for (const int64_t id : ids) WaitForState(id, "succeeded");
  std::printf("5 jobs of 2 x 100 ms on 2 workers: %.3f s\n", SecondsSince(start));
  // The two s1 jobs never overlapped (the second found steps done: it resumed, as a re-run does).
  const auto s1 = Runs("lab/s1");
  ASSERT_EQ(s1.size(), 2u);
  const auto& [p1, begin1, end1] = s1[0];
  const auto& [p2, begin2, end2] = s1[1];
  EXPECT_TRUE(end1 <= begin2 || end2 <= begin1) << begin1 << "-" << end1 << " vs " << begin2 << "-" << end2;
  // At most two processors at any moment, and two at some moment.
  std::vector<std::pair<int64_t, int>> events;
  for (const char* session : {"lab/s1", "lab/s2", "lab/s3", "lab/s4"}) {
    for (const auto& [pid, begin, end] : Runs(session)) {
      events.push_back({begin, +1});
      events.push_back({end, -1});
    }
  }
  std::sort(events.begin(), events.end());  // an end before a begin at the same ms
  int running = 0, most = 0;
  for (const auto& [ms, change] : events) most = std::max(most, running += change);
  EXPECT_EQ(most, 2);
}

TEST_F(ServerTest, BadRequestsGetTheirStatus) {
  StartService(Options());
  const std::vector<std::tuple<std::string, int, std::string>> cases = {
      {R"({"session": "/etc"})", 400, "absolute"},
      {R"({"session": "../outside"})", 400, "(..)"},
      {R"({"session": "lab/../lab/s1"})", 400, "(..)"},
      {R"({"session": "escape"})", 403, "symlink"},
      {R"({"session": "lab/empty"})", 404, "not a session"},
      {R"({"session": "lab/none"})", 404, "no session folder"},
      {R"({"session": "lab/s1", "priority": 1})", 400, "unknown field 'priority'"},
      {R"({"session": "lab/s1", "steps": "ps"})", 400, "steps"},
      {R"({"session": "lab/s1", "params": {"a": null}})", 400, "params.a"},
      {"{not json", 400, "not valid JSON"},
      {"", 400, "not valid JSON"},
      {R"({"session": "lab/s1", "params": {"x": ")" + std::string(70 * 1024, 'a') + "\"}}", 413, "larger than 65536"},
  };
  for (const auto& [body, status, message] : cases) {
    const auto [got, json] = Submit(body);
    EXPECT_EQ(got, status) << body.substr(0, 80) << " -> " << json.dump();
    ASSERT_TRUE(json.is_object() && json.contains("error")) << body.substr(0, 80);
    EXPECT_NE(json["error"].get<std::string>().find(message), std::string::npos) << json.dump();
  }
  const auto [list_status, list] = GetJson("/jobs");
  EXPECT_EQ(list["jobs"].size(), 0u) << "a refused request queued a job";

  for (const char* path : {"/jobs/999", "/jobs/abc", "/jobs/99999999999999999999", "/jobs/999/artifacts", "/nowhere"}) {
    const auto [status, json] = GetJson(path);
    EXPECT_EQ(status, 404) << path;
    EXPECT_TRUE(json.contains("error")) << path;
  }
  httplib::Result res = client_->Delete("/jobs/999");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 404);

  // Artifacts: nothing outside the job's run folder, by `..`, absolute path or symlink.
  const int64_t id = SubmitOk({{"session", "lab/s1"}, {"steps", {"a"}}, {"params", Params(10)}});
  WaitForState(id, "succeeded");
  const fs::path run_dir = root_ / "lab" / "s1" / "processed" / "default";
  fs::create_symlink(root_ / "lab" / "s1" / "session.json", run_dir / "leak.json");
  fs::create_symlink(base_ / "outside", run_dir / "out");
  const std::string prefix = "/jobs/" + std::to_string(id) + "/artifacts/";
  for (const char* rel : {"../../session.json", "%2e%2e/%2e%2e/session.json", "a/../../x", "/etc/passwd", "leak.json",
                          "out/session.json"}) {
    const auto [status, json] = GetJson(prefix + rel);
    EXPECT_TRUE(status == 403 || status == 404) << rel << " -> " << status;
    EXPECT_TRUE(json.contains("error")) << rel;
  }
  EXPECT_EQ(GetJson(prefix + "leak.json").first, 403);
  EXPECT_EQ(GetJson(prefix + "none.txt").first, 404);
  res = client_->Get((prefix + "a.txt").c_str());
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
}

TEST_F(ServerTest, TokenIsRequiredWhenConfigured) {
  ServiceOptions options = Options();
  options.token = "s3cret-token";
  StartService(options);  // client_ without a token
  for (const char* path : {"/jobs", "/sessions", "/info", "/jobs/1", "/jobs/1/artifacts"}) {
    httplib::Result res = client_->Get(path);
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 401) << path;
  }
  // The status page's own files hold no data and load without it (the page then asks for it).
  for (const char* path : {"/", "/ui/status.js", "/ui/status.css"}) EXPECT_EQ(client_->Get(path)->status, 200) << path;
  EXPECT_EQ(GetJson("/ui/info").second, Json({{"token_required", true}}));
  // The page's cookie (percent-encoded, among others) lets links be followed: reads only.
  const httplib::Headers with_cookie = {{"Cookie", "theme=dark; m23_token=s3cret%2Dtoken; x=1"}};
  EXPECT_EQ(client_->Get("/jobs", with_cookie)->status, 200);
  EXPECT_EQ(client_->Get("/jobs", {{"Cookie", "m23_token=s3cret-tokeN"}})->status, 401);
  EXPECT_EQ(client_->Get("/jobs", {{"Cookie", "other_m23_token=s3cret-token"}})->status, 401);
  httplib::Result by_cookie = client_->Post("/jobs", with_cookie, R"({"session": "lab/s1"})", "application/json");
  ASSERT_TRUE(by_cookie);
  EXPECT_EQ(by_cookie->status, 401) << "a cookie must not submit";
  const auto [status, json] = Submit(Json{{"session", "lab/s1"}});
  EXPECT_EQ(status, 401);
  EXPECT_TRUE(json.contains("error"));
  client_->set_bearer_token_auth("wrong-token!");
  EXPECT_EQ(client_->Get("/jobs")->status, 401);
  client_->set_bearer_token_auth("s3cret-token");
  EXPECT_EQ(client_->Get("/jobs")->status, 200);
  EXPECT_EQ(Submit(Json{{"session", "lab/s1"}, {"params", Params(10)}}).first, 201);
}

TEST_F(ServerTest, NonLoopbackNeedsAToken) {
  ServiceOptions options = Options();
  options.listen = "0.0.0.0:0";
  StatusOr<std::unique_ptr<ProcessingService>> refused = ProcessingService::Start(options);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), StatusCode::kInvalidInput);
  EXPECT_NE(refused.status().message().find("token: required"), std::string::npos) << refused.status().message();
}

TEST_F(ServerTest, OneServicePerDatabase) {
  StartService(Options());
  StatusOr<std::unique_ptr<ProcessingService>> second = ProcessingService::Start(Options());
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.status().code(), StatusCode::kBusy) << second.status().ToString();
}

TEST_F(ServerTest, ChunkedOrUnsizedBodiesAndWrongMethodsAreRefused) {
  StartService(Options());
  // A chunked body: refused (411) as soon as the head has arrived, before any chunk is read, so
  // however large it would be it is never held. (The head alone is sent: the server closes the
  // connection after answering, and unread bytes would turn that close into a reset.)
  RawConnection chunked(service_->port());
  ASSERT_TRUE(chunked.connected());
  chunked.Send("POST /jobs HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\n");
  const std::string answer = chunked.ReadAll();
  EXPECT_EQ(answer.rfind("HTTP/1.1 411", 0), 0u) << answer.substr(0, 200);
  EXPECT_NE(answer.find("Content-Length"), std::string::npos);
  // A POST without Content-Length would be read to the end of the connection: refused too.
  RawConnection unsized(service_->port());
  unsized.Send("POST /jobs HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
  EXPECT_EQ(unsized.ReadAll().rfind("HTTP/1.1 411", 0), 0u);
  EXPECT_EQ(GetJson("/jobs").second["jobs"].size(), 0u);
  // A known resource with a method it does not take: 405 and what it allows.
  for (const auto& [method, path, allowed] : std::vector<std::tuple<std::string, std::string, std::string>>{
           {"PUT", "/jobs", "GET, POST"}, {"POST", "/sessions", "GET"}, {"PATCH", "/jobs/1", "GET, DELETE"}}) {
    httplib::Request req;
    req.method = method;
    req.path = path;
    req.body = "{}";
    req.set_header("Content-Type", "application/json");
    httplib::Result res = client_->send(req);
    ASSERT_TRUE(res) << method << " " << path;
    EXPECT_EQ(res->status, 405) << method << " " << path;
    EXPECT_EQ(res->get_header_value("Allow"), allowed) << method << " " << path;
  }
  EXPECT_EQ(GetJson("/nowhere").first, 404);
}

TEST_F(ServerTest, APortInUseIsRefused) {
  StartService(Options());
  ServiceOptions second = Options();
  second.root = base_ / "outside";  // another database: only the port is shared
  second.listen = "127.0.0.1:" + std::to_string(service_->port());
  StatusOr<std::unique_ptr<ProcessingService>> refused = ProcessingService::Start(second);
  ASSERT_FALSE(refused.ok()) << "a second service bound the port in use";
  EXPECT_NE(refused.status().message().find("cannot bind"), std::string::npos) << refused.status().message();
}

TEST_F(ServerTest, SlowClientsDoNotStopOthersBeingAnswered) {
  StartService(Options());  // the default pool (httplib's own, fixed at 8 threads, fails this)
  // 16 clients that each send a header line every 300 ms (inside httplib's per-read timeout).
  std::vector<std::unique_ptr<RawConnection>> slow;
  for (int i = 0; i < 16; ++i) {
    slow.push_back(std::make_unique<RawConnection>(service_->port()));
    ASSERT_TRUE(slow.back()->connected());
    slow.back()->Send("GET /jobs HTTP/1.1\r\n");
  }
  std::atomic<bool> done{false};
  std::thread trickle([&] {
    for (int line = 0; !done; ++line) {
      for (auto& c : slow) c->Send("X-Slow-" + std::to_string(line) + ": 1\r\n");
      std::this_thread::sleep_for(std::chrono::milliseconds(300));
    }
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  double worst = 0;
  for (int i = 0; i < 5; ++i) {
    const auto start = Clock::now();
    const auto [status, json] = GetJson("/jobs");
    worst = std::max(worst, SecondsSince(start));
    EXPECT_EQ(status, 200);
  }
  done = true;
  trickle.join();
  EXPECT_LT(worst, 2.0) << "an ordinary request waited behind the slow clients";
}

}  // namespace
}  // namespace m23
