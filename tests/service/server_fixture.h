// The fixture of the service's server tests (service_server_test.cc, and service_slurm_test.cc on
// a test Slurm cluster): a ROOT of four fake sessions, a link out of it, a real service on a
// loopback port, an HTTP client, and helpers to submit, poll and read the fake processor's runs.
#pragma once

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <httplib.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <thread>

#include "core/file_util.h"
#include "core/json.h"
#include "core/logging.h"
#include "service/service.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

inline double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// A raw TCP connection to 127.0.0.1:port, for requests httplib's client will not send.
class RawConnection {
 public:
  explicit RawConnection(int port) : fd_(::socket(AF_INET, SOCK_STREAM, 0)) {
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_port = htons(static_cast<uint16_t>(port));
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    connected_ = ::connect(fd_, reinterpret_cast<sockaddr*>(&address), sizeof address) == 0;
    timeval timeout{10, 0};
    ::setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);
  }
  ~RawConnection() { ::close(fd_); }
  bool connected() const { return connected_; }
  bool Send(const std::string& bytes) {
    return ::send(fd_, bytes.data(), bytes.size(), MSG_NOSIGNAL) == ssize_t(bytes.size());
  }
  // Everything until the server closes the connection or 10 s pass.
  std::string ReadAll() {
    std::string out;
    char buffer[4096];
    for (ssize_t n; (n = ::recv(fd_, buffer, sizeof buffer, 0)) > 0;) out.append(buffer, static_cast<size_t>(n));
    return out;
  }

 private:
  int fd_;
  bool connected_ = false;
};

class ServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    base_ = fs::canonical(testing::MakeTempDir("service-server"));
    root_ = base_ / "sessions";
    for (const char* name : {"lab/s1", "lab/s2", "lab/s3", "lab/s4"}) MakeSession(root_ / name);
    fs::create_directories(root_ / "lab" / "empty");
    fs::create_directories(base_ / "outside");
    std::ofstream(base_ / "outside" / "session.json") << "{}";
    fs::create_directory_symlink(base_ / "outside", root_ / "escape");
  }
  void TearDown() override { service_.reset(); }

  static void MakeSession(const fs::path& dir) {
    fs::create_directories(dir / "frames");
    std::ofstream(dir / "session.json") << R"({"schema_version": 1})";
  }

  virtual ServiceOptions Options() const {
    ServiceOptions options;
    options.root = root_;
    options.listen = "127.0.0.1:0";
    options.processor = M23_FAKE_PROCESSOR;
    options.cancel_grace_ms = 2000;
    options.poll_interval_ms = 10;
    return options;
  }

  void StartService(ServiceOptions options) {
    StatusOr<std::unique_ptr<ProcessingService>> started = ProcessingService::Start(std::move(options));
    ASSERT_TRUE(started.ok()) << started.status().ToString();
    service_ = std::move(*started);
    Connect(service_->port());
  }
  // A service in a child process (for kill -9), connected to; its pid.
  pid_t StartServiceInChild() {
    int port_pipe[2];
    EXPECT_EQ(::pipe(port_pipe), 0);
    const pid_t server = ::fork();
    EXPECT_GE(server, 0);
    if (server == 0) {
      ::close(port_pipe[0]);
      StatusOr<std::unique_ptr<ProcessingService>> started = ProcessingService::Start(Options());
      const int port = started.ok() ? (*started)->port() : -1;
      (void)!::write(port_pipe[1], &port, sizeof port);
      while (true) ::pause();
    }
    ::close(port_pipe[1]);
    int port = -1;
    EXPECT_EQ(::read(port_pipe[0], &port, sizeof port), static_cast<ssize_t>(sizeof port));
    ::close(port_pipe[0]);
    EXPECT_GT(port, 0);
    Connect(port);
    return server;
  }
  void Connect(int port) {
    client_ = std::make_unique<httplib::Client>("127.0.0.1", port);
    client_->set_read_timeout(10, 0);
    if (!token_.empty()) client_->set_bearer_token_auth(token_.c_str());
  }

  // POST /jobs; the status and the parsed answer.
  std::pair<int, Json> Submit(const Json& body) { return Submit(body.dump()); }
  std::pair<int, Json> Submit(const std::string& body) {
    httplib::Result res = client_->Post("/jobs", body, "application/json");
    EXPECT_TRUE(res) << "POST /jobs: " << httplib::to_string(res.error());
    if (!res) return {0, Json()};
    return {res->status, Json::parse(res->body, nullptr, false)};
  }
  int64_t SubmitOk(const Json& body) {
    const auto [status, json] = Submit(body);
    EXPECT_EQ(status, 201) << json.dump();
    EXPECT_EQ(json.value("state", ""), "queued") << json.dump();
    return json.value("id", int64_t{-1});
  }
  std::pair<int, Json> GetJson(const std::string& path) {
    httplib::Result res = client_->Get(path.c_str());
    EXPECT_TRUE(res) << "GET " << path;
    if (!res) return {0, Json()};
    return {res->status, Json::parse(res->body, nullptr, false)};
  }
  Json GetJob(int64_t id) {
    const auto [status, json] = GetJson("/jobs/" + std::to_string(id));
    EXPECT_EQ(status, 200) << json.dump();
    return json;
  }
  // Polls GET /jobs/{id} until `done` holds (or fails the test after `timeout_s`).
  template <typename Pred>
  Json WaitFor(int64_t id, Pred done, double timeout_s = 10) {
    const Clock::time_point start = Clock::now();
    Json job;
    while (SecondsSince(start) < timeout_s) {
      job = GetJob(id);
      if (done(job)) return job;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    ADD_FAILURE() << "timed out waiting on job " << id << ": " << job.dump(2);
    return job;
  }
  Json WaitForState(int64_t id, const std::string& state, double timeout_s = 10) {
    return WaitFor(
        id, [&](const Json& j) { return j["state"] == state; }, timeout_s);
  }
  // Waits until job `id` runs with a processor, cancels it (DELETE answers 202) and waits until it
  // is cancelled: the job, its processor's pid, and the seconds from DELETE to cancelled.
  std::tuple<Json, pid_t, double> CancelRunning(int64_t id, double timeout_s = 10) {
    const Json running = WaitFor(
        id, [](const Json& j) { return j["state"] == "running" && ProcessorPid(j) > 0; }, timeout_s);
    const pid_t pid = ProcessorPid(running);
    EXPECT_GT(pid, 0);
    EXPECT_FALSE(ProcessGone(pid));
    const Clock::time_point start = Clock::now();
    httplib::Result res = client_->Delete(("/jobs/" + std::to_string(id)).c_str());
    EXPECT_TRUE(res);
    if (res) {
      EXPECT_EQ(res->status, 202) << res->body;
    }
    const Json job = WaitForState(id, "cancelled", timeout_s);
    return {job, pid, SecondsSince(start)};
  }
  // The fake processor's pid, from the log tail.
  static pid_t ProcessorPid(const Json& job) {
    pid_t pid = 0;
    for (const Json& line : job["log_tail"]) {
      std::sscanf(line.get<std::string>().c_str(), "fake processor pid %d", &pid);
    }
    return pid;
  }
  // No such process, or a zombie (an orphan waits for its new parent, init, to reap it).
  static bool ProcessGone(pid_t pid) {
    if (::kill(pid, 0) != 0 && errno == ESRCH) return true;
    std::ifstream stat("/proc/" + std::to_string(pid) + "/stat");
    std::string text((std::istreambuf_iterator<char>(stat)), std::istreambuf_iterator<char>());
    const size_t paren = text.rfind(')');
    return paren != std::string::npos && paren + 2 < text.size() && text[paren + 2] == 'Z';
  }
  // "begin"/"end" lines of a session's runs.txt: (pid, begin ms, end ms; end 0 if none).
  std::vector<std::array<int64_t, 3>> Runs(const std::string& session) const {
    std::ifstream in(root_ / session / "processed" / "default" / "runs.txt");
    std::map<int64_t, std::array<int64_t, 3>> runs;
    std::string kind;
    int64_t pid, ms;
    while (in >> kind >> pid >> ms) {
      auto& run = runs.try_emplace(pid, std::array<int64_t, 3>{pid, 0, 0}).first->second;
      run[kind == "begin" ? 1 : 2] = ms;
    }
    std::vector<std::array<int64_t, 3>> list;
    for (const auto& [p, run] : runs) list.push_back(run);
    return list;
  }
  static Json Params(int step_ms, Json extra = Json::object()) {
    extra["step_ms"] = step_ms;
    return {{"fake", extra}};
  }

  // Two jobs of three steps on one worker: the first (150 ms steps, s1) under way in step b, the
  // second (s2) queued behind it. Returns their ids and the first one's processor pid.
  std::tuple<int64_t, int64_t, pid_t> SubmitRunningAndQueued() {
    const Json steps = {"a", "b", "c"};
    const int64_t first = SubmitOk({{"session", "lab/s1"}, {"steps", steps}, {"params", Params(150)}});
    const int64_t second = SubmitOk({{"session", "lab/s2"}, {"steps", steps}, {"params", Params(50)}});
    const Json running = WaitFor(first, [](const Json& j) { return j["progress"]["index"] == 2; });
    EXPECT_EQ(GetJob(second)["state"], "queued");
    return {first, second, ProcessorPid(running)};
  }
  // After the service running those two jobs stopped: a new service on the same database runs
  // both to completion, the first one again (resuming: step a is skipped).
  void ExpectBothCompleteAfterRestart(int64_t first, int64_t second, Clock::time_point stop_time) {
    StartService(Options());
    const Json a = WaitForState(first, "succeeded");
    const Json b = WaitForState(second, "succeeded");
    std::printf("restart -> both succeeded %.3f s after the stop\n", SecondsSince(stop_time));
    EXPECT_EQ(a["attempts"], 2);
    EXPECT_EQ(a["metrics"]["steps_skipped"], 1);  // step a was done before the stop
    EXPECT_EQ(a["metrics"]["steps_run"], 2);
    EXPECT_NE(a["log_tail"].dump().find("step a already done, skipped"), std::string::npos);
    EXPECT_EQ(b["attempts"], 1);
    EXPECT_EQ(Runs("lab/s1").size(), 2u);
    EXPECT_EQ(Runs("lab/s2").size(), 1u);
  }

  fs::path base_, root_;
  std::string token_;
  std::unique_ptr<ProcessingService> service_;
  std::unique_ptr<httplib::Client> client_;
};

}  // namespace m23
