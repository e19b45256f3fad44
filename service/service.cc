#include "service/service.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <fmt/format.h>
#include <httplib.h>
#include <sys/file.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <charconv>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <fstream>
#include <mutex>
#include <optional>
#include <regex>
#include <thread>

#include "core/file_util.h"
#include "core/json.h"
#include "core/logging.h"
#include "service/internal/job_store.h"
#include "service/internal/paths.h"
#include "service/internal/processor.h"
#include "service/internal/scheduler.h"
#include "service/internal/web_assets.h"

namespace m23 {
namespace fs = std::filesystem;
namespace {

// httplib's ThreadPool has a fixed number of threads, each held by one connection until it
// closes: a few clients that send their requests slowly (a header line every few seconds, within
// httplib's per-read timeout) would hold them all and nobody else would be answered. This pool
// starts with a few threads and starts another whenever a connection arrives and none is idle,
// up to `max`; beyond that, connections wait for a thread.
class ElasticPool : public httplib::TaskQueue {
 public:
  ElasticPool(size_t start, size_t max) : max_(max) {
    std::lock_guard lock(mutex_);
    while (threads_.size() < std::min(start, max)) Spawn();
  }
  ~ElasticPool() override = default;

  void enqueue(std::function<void()> fn) override {
    {
      std::lock_guard lock(mutex_);
      jobs_.push_back(std::move(fn));
      if (idle_ < jobs_.size() && threads_.size() < max_) Spawn();
    }
    cond_.notify_one();
  }

  void shutdown() override {
    {
      std::lock_guard lock(mutex_);
      shutdown_ = true;
    }
    cond_.notify_all();
    for (std::thread& t : threads_) t.join();  // no thread is started once shutdown_ is set
  }

 private:
  void Spawn() {  // mutex_ held
    threads_.emplace_back([this] {
      for (;;) {
        std::function<void()> fn;
        {
          std::unique_lock lock(mutex_);
          ++idle_;
          cond_.wait(lock, [&] { return !jobs_.empty() || shutdown_; });
          --idle_;
          if (jobs_.empty()) return;  // shutting down
          fn = std::move(jobs_.front());
          jobs_.pop_front();
        }
        fn();
      }
    });
  }

  const size_t max_;
  std::mutex mutex_;
  std::condition_variable cond_;
  std::deque<std::function<void()>> jobs_;
  std::vector<std::thread> threads_;
  size_t idle_ = 0;
  bool shutdown_ = false;
};

// The routes and the methods each allows, for 405 and its Allow header.
const std::vector<std::pair<std::regex, std::string>>& RouteMethods() {
  static const std::vector<std::pair<std::regex, std::string>> routes = {
      {std::regex("/"), "GET"},
      {std::regex("/ui/[^/]+"), "GET"},
      {std::regex("/favicon.ico"), "GET"},
      {std::regex("/info"), "GET"},
      {std::regex("/sessions"), "GET"},
      {std::regex("/jobs"), "GET, POST"},
      {std::regex("/jobs/[^/]+"), "GET, DELETE"},
      {std::regex("/jobs/[^/]+/log"), "GET"},
      {std::regex("/jobs/[^/]+/artifacts(/.+)?"), "GET"},
  };
  return routes;
}

// An exclusive flock on a file beside the database: one service per database.
class DatabaseLock {
 public:
  static StatusOr<std::unique_ptr<DatabaseLock>> Acquire(const fs::path& db_path) {
    const fs::path path = db_path.string() + ".lock";
    const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd < 0) return IoError(path.string() + ": cannot open: " + std::strerror(errno));
    auto lock = std::unique_ptr<DatabaseLock>(new DatabaseLock(fd));
    if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
      return Busy(db_path.string() + ": another merge23d serve is using this job database");
    }
    return lock;
  }
  ~DatabaseLock() { ::close(fd_); }
  DatabaseLock(const DatabaseLock&) = delete;
  DatabaseLock& operator=(const DatabaseLock&) = delete;

 private:
  explicit DatabaseLock(int fd) : fd_(fd) {}
  int fd_;
};

// Compares in time independent of where the tokens differ (their length is not secret).
bool TokensEqual(const std::string& given, const std::string& expected) {
  if (given.size() != expected.size()) return false;
  unsigned char diff = 0;
  for (size_t i = 0; i < given.size(); ++i) diff |= static_cast<unsigned char>(given[i] ^ expected[i]);
  return diff == 0;
}

// The status page's own files and whether a token is needed: nothing of the service's data, so
// a browser can load them before it has the token (the page then asks for it).
bool IsPublicPath(const std::string& path) {
  return path == "/" || path == "/favicon.ico" || path.rfind("/ui/", 0) == 0;
}

// `%XX` escapes decoded (as encodeURIComponent writes them); anything else kept as it is.
std::string PercentDecoded(std::string_view text) {
  std::string out;
  for (size_t i = 0; i < text.size(); ++i) {
    unsigned byte = 0;
    const char* hex = text.data() + i + 1;
    if (text[i] == '%' && i + 2 < text.size() && std::from_chars(hex, hex + 2, byte, 16).ptr == hex + 2) {
      out += static_cast<char>(byte);
      i += 2;
    } else {
      out += text[i];
    }
  }
  return out;
}

// The token a browser sends with a link it follows (a report, a log): the status page keeps it in
// the same-site cookie `m23_token`. Empty when there is none.
std::string CookieToken(const httplib::Request& req) {
  const std::string cookies = req.get_header_value("Cookie");
  static constexpr std::string_view kName = "m23_token=";
  for (size_t at = 0; at < cookies.size();) {
    while (at < cookies.size() && (cookies[at] == ' ' || cookies[at] == ';')) ++at;
    const size_t end = std::min(cookies.find(';', at), cookies.size());
    const std::string_view cookie = std::string_view(cookies).substr(at, end - at);
    if (cookie.substr(0, kName.size()) == kName) return PercentDecoded(cookie.substr(kName.size()));
    at = end;
  }
  return {};
}

int HttpStatusFor(const Status& status) {
  switch (status.code()) {
    case StatusCode::kInvalidInput: return 400;
    case StatusCode::kPermission: return 403;
    case StatusCode::kNotFound: return 404;
    case StatusCode::kBusy: return 409;
    default: return 500;
  }
}

void ReplyJson(httplib::Response& res, int status, const Json& body) {
  res.status = status;
  res.set_content(DumpJson(body), "application/json");
}

void ReplyError(httplib::Response& res, int status, const std::string& message) {
  ReplyJson(res, status, {{"error", message}});
}

void ReplyError(httplib::Response& res, const Status& status) {
  ReplyError(res, HttpStatusFor(status), status.message());
}

std::string ContentTypeFor(const fs::path& file) {
  const std::string ext = file.extension().string();
  if (ext == ".json") return "application/json";
  if (ext == ".html") return "text/html; charset=utf-8";
  if (ext == ".js") return "text/javascript; charset=utf-8";
  if (ext == ".css") return "text/css; charset=utf-8";
  if (ext == ".svg") return "image/svg+xml";
  if (ext == ".txt" || ext == ".log" || ext == ".toml" || ext == ".csv" || ext == ".lp") return "text/plain";
  if (ext == ".png") return "image/png";
  if (ext == ".jpg" || ext == ".jpeg") return "image/jpeg";
  return "application/octet-stream";
}

}  // namespace

StatusOr<ListenAddress> ParseListenAddress(const std::string& text, const std::string& field) {
  const auto bad = [&](const std::string& why) {
    return InvalidInput(field + ": expected HOST:PORT (e.g. 127.0.0.1:8080 or [::1]:8080), got '" + text + "': " + why);
  };
  const size_t colon = text.rfind(':');
  if (colon == std::string::npos) return bad("no port");
  ListenAddress address;
  address.host = text.substr(0, colon);
  if (address.host.size() >= 2 && address.host.front() == '[' && address.host.back() == ']') {
    address.host = address.host.substr(1, address.host.size() - 2);
  }
  if (address.host.empty()) return bad("no host");
  const std::string port = text.substr(colon + 1);
  const auto [end, error] = std::from_chars(port.data(), port.data() + port.size(), address.port);
  if (port.empty() || error != std::errc() || end != port.data() + port.size() || address.port < 0 ||
      address.port > 65535) {
    return bad("the port must be 0 to 65535");
  }
  return address;
}

bool IsLoopbackHost(const std::string& host) {
  if (host == "localhost") return true;
  in_addr v4{};
  if (::inet_pton(AF_INET, host.c_str(), &v4) == 1) return (ntohl(v4.s_addr) >> 24) == 127;
  in6_addr v6{};
  if (::inet_pton(AF_INET6, host.c_str(), &v6) == 1) return IN6_IS_ADDR_LOOPBACK(&v6);
  return false;
}

Status ServiceOptions::Check() const {
  std::error_code ec;
  if (root.empty()) return InvalidInput("root: required (the folder of the sessions)");
  if (!fs::is_directory(root, ec)) return InvalidInput("root: " + root.string() + " is not a folder");
  M23_ASSIGN_OR_RETURN(const ListenAddress address, ParseListenAddress(listen));
  if (!IsLoopbackHost(address.host) && token.empty()) {
    return InvalidInput("token: required when listening on a non-loopback address (" + listen +
                        "); give one with --token-file or $M23_SERVE_TOKEN");
  }
  if (token.find_first_of(" \t\r\n") != std::string::npos) return InvalidInput("token: must not contain white space");
  if (workers < 1 || workers > 64) return InvalidInput("workers: expected 1 to 64, got " + std::to_string(workers));
  if (executor != "local" && executor != "slurm") {
    return InvalidInput("executor: expected 'local' or 'slurm', got '" + executor + "'");
  }
  if (executor == "slurm") {
    M23_RETURN_IF_ERROR(slurm.Check());
    if (slurm_poll_ms < 100 || slurm_poll_ms > 60000) {
      return InvalidInput("slurm_poll_ms: expected 100 to 60000, got " + std::to_string(slurm_poll_ms));
    }
  }
  // The nodes' processor (slurm.command) need not exist here.
  if (executor == "local" && !processor.empty() && ::access(processor.c_str(), X_OK) != 0) {
    return InvalidInput("processor: " + processor.string() + " is not an executable file");
  }
  if (max_body_bytes == 0) return InvalidInput("max_body_bytes: expected > 0");
  if (cancel_grace_ms < 0)
    return InvalidInput("cancel_grace_ms: expected >= 0, got " + std::to_string(cancel_grace_ms));
  if (poll_interval_ms < 1 || poll_interval_ms > 1000) {
    return InvalidInput("poll_interval_ms: expected 1 to 1000, got " + std::to_string(poll_interval_ms));
  }
  if (log_tail_lines < 0 || log_tail_lines > 1000) {
    return InvalidInput("log_tail_lines: expected 0 to 1000, got " + std::to_string(log_tail_lines));
  }
  if (http_threads < 1 || http_threads > 1024) {
    return InvalidInput("http_threads: expected 1 to 1024, got " + std::to_string(http_threads));
  }

  return Status::Ok();
}

struct ProcessingService::Impl {
  ServiceOptions options;
  fs::path root;  // canonical
  std::unique_ptr<DatabaseLock> db_lock;
  std::unique_ptr<JobStore> store;
  std::unique_ptr<SlurmClient> slurm;  // executor slurm; declared before the scheduler that uses it
  std::unique_ptr<Scheduler> scheduler;
  httplib::Server server;
  std::thread listener;
  std::atomic<bool> listener_done{false};
  ListenAddress address;
  std::mutex stop_mutex;
  bool stopped = false;

  void Routes();
  // The job of a request's first match, or a 404 already written.
  std::optional<Job> FindJob(const httplib::Request& req, httplib::Response& res);
  // The canonical folder whose files are the job's artifacts.
  StatusOr<fs::path> ArtifactDir(const Job& job) const;
  Json JobJson(const Job& job, bool with_log) const;
};

std::optional<Job> ProcessingService::Impl::FindJob(const httplib::Request& req, httplib::Response& res) {
  const std::string text = req.matches[1];
  int64_t id = 0;
  const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), id);
  if (error != std::errc() || end != text.data() + text.size()) {
    ReplyError(res, 404, "no job " + text);
    return std::nullopt;
  }
  StatusOr<Job> job = store->Get(id);
  if (!job.ok()) {
    ReplyError(res, job.status());
    return std::nullopt;
  }
  return *job;
}

StatusOr<fs::path> ProcessingService::Impl::ArtifactDir(const Job& job) const {
  const fs::path dir =
      job.run_dir.empty() ? fs::path(job.session_dir) / "processed" / "default" : fs::path(job.run_dir);
  std::error_code ec;
  const fs::path canonical = fs::canonical(dir, ec);
  if (ec) return NotFound("job " + std::to_string(job.id) + " has no artifacts yet");
  if (!IsWithin(canonical, job.session_dir) || !IsWithin(canonical, root)) {
    return PermissionDenied("job " + std::to_string(job.id) + ": its run folder leaves the session");
  }
  return canonical;
}

Json ProcessingService::Impl::JobJson(const Job& job, bool with_log) const {
  Json json = job.ToJson();
  if (with_log)
    json["log_tail"] = ReadLogTail(JobFilesDir(options.jobs_dir, job.id) / "log.txt", options.log_tail_lines);
  return json;
}

void ProcessingService::Impl::Routes() {
  server.set_payload_max_length(options.max_body_bytes);
  server.new_task_queue = [threads = options.http_threads] {
    return new ElasticPool(std::min(4, threads), static_cast<size_t>(threads));
  };
  // httplib also sets SO_REUSEPORT, which lets a second service bind the same port and share its
  // traffic: only SO_REUSEADDR (a restart need not wait for TIME_WAIT), so a port in use is refused.
  server.set_socket_options([](socket_t sock) {
    int yes = 1;
    ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
  });
  // Runs once the request's head has arrived, before its body is read.
  server.set_pre_routing_handler([this](const httplib::Request& req, httplib::Response& res) {
    const bool has_body = req.method == "POST" || req.method == "PUT" || req.method == "PATCH";
    // httplib applies the body limit to Content-Length only: a chunked body (or one read to the
    // end of the connection) would be read whole, however large.
    if (req.has_header("Transfer-Encoding") || (has_body && !req.has_header("Content-Length"))) {
      ReplyError(res, 411,
                 "send the request body with a Content-Length (at most " + std::to_string(options.max_body_bytes) +
                     " bytes), not chunked");
      res.set_header("Connection", "close");
      return httplib::Server::HandlerResponse::Handled;
    }
    if (options.token.empty() || IsPublicPath(req.path)) return httplib::Server::HandlerResponse::Unhandled;
    const std::string header = req.get_header_value("Authorization");
    static constexpr std::string_view kBearer = "Bearer ";
    if (header.rfind(kBearer, 0) == 0 && TokensEqual(header.substr(kBearer.size()), options.token)) {
      return httplib::Server::HandlerResponse::Unhandled;
    }
    // A link the browser follows carries the status page's cookie; it may only read (a
    // same-site cookie is not sent by other sites, and nothing that changes a job takes it).
    if ((req.method == "GET" || req.method == "HEAD") && TokensEqual(CookieToken(req), options.token)) {
      return httplib::Server::HandlerResponse::Unhandled;
    }
    res.set_header("WWW-Authenticate", "Bearer");
    ReplyError(res, 401, "this service needs 'Authorization: Bearer <token>'");
    return httplib::Server::HandlerResponse::Handled;
  });
  // Answers httplib gives on its own (no route, body too large) get a JSON body too.
  server.set_error_handler([this](const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) return;
    if (res.status == 404) {
      for (const auto& [pattern, allowed] : RouteMethods()) {
        if (std::regex_match(req.path, pattern)) {
          res.set_header("Allow", allowed);
          return ReplyError(res, 405, req.method + " is not allowed on " + req.path + " (allowed: " + allowed + ")");
        }
      }
    }
    if (res.status == 413) {
      ReplyError(res, 413, "request body larger than " + std::to_string(options.max_body_bytes) + " bytes");
    } else {
      ReplyError(res, res.status, res.status == 404 ? "no such resource" : "request refused");
    }
  });
  server.set_exception_handler([](const httplib::Request& req, httplib::Response& res, std::exception_ptr error) {
    std::string what = "unknown exception";
    try {
      std::rethrow_exception(error);
    } catch (const std::exception& e) {
      what = e.what();
    } catch (...) {
    }
    GetLogger("service")->error("{} {}: {}", req.method, req.path, what);
    ReplyError(res, 500, "internal error: " + what);
  });

  // The status page: static files; its script reads everything through the API below.
  const auto serve_asset = [](const std::string& name, httplib::Response& res) {
    const EmbeddedFile* file = FindEmbeddedFile(WebAssets(), name);
    if (!file) return false;
    res.set_content(std::string(file->text), ContentTypeFor(name));
    res.set_header("Content-Security-Policy",
                   "default-src 'self'; img-src 'self' data:; script-src 'self'; style-src 'self'; "
                   "object-src 'none'; base-uri 'none'; frame-ancestors 'none'");
    res.set_header("X-Content-Type-Options", "nosniff");
    res.set_header("Cache-Control", "no-cache");
    return true;
  };
  server.Get("/", [serve_asset](const httplib::Request&, httplib::Response& res) { serve_asset("status.html", res); });
  server.Get(R"(/ui/([^/]+))", [this, serve_asset](const httplib::Request& req, httplib::Response& res) {
    const std::string name = req.matches[1];
    if (name == "info") return ReplyJson(res, 200, {{"token_required", !options.token.empty()}});
    if (!serve_asset(name, res)) ReplyError(res, 404, "no such file of the status page: " + name);
  });
  // Browsers ask for it on every page (the report's too): no icon, and no 401 in their console.
  server.Get("/favicon.ico", [](const httplib::Request&, httplib::Response& res) { res.status = 204; });
  server.Get("/info", [this](const httplib::Request&, httplib::Response& res) {
    ReplyJson(res, 200, {{"root", root.string()}, {"workers", options.workers}, {"executor", options.executor}});
  });
  server.Get("/sessions", [this](const httplib::Request&, httplib::Response& res) {
    ReplyJson(res, 200, {{"sessions", ListSessions(root)}});
  });
  server.Post("/jobs", [this](const httplib::Request& req, httplib::Response& res) {
    StatusOr<JobRequest> request = ParseJobRequest(req.body);
    if (!request.ok()) return ReplyError(res, request.status());
    StatusOr<fs::path> session_dir = ResolveSessionDir(root, request->session);
    if (!session_dir.ok()) return ReplyError(res, session_dir.status());
    request->session = fs::path(request->session).lexically_normal().generic_string();
    while (request->session.size() > 1 && request->session.back() == '/') request->session.pop_back();
    StatusOr<Job> job = store->Insert(*request, session_dir->string());
    if (!job.ok()) return ReplyError(res, job.status());
    GetLogger("service")->info("job {} ({}) queued", job->id, job->session);
    scheduler->Notify();
    res.set_header("Location", "/jobs/" + std::to_string(job->id));
    ReplyJson(res, 201, JobJson(*job, false));
  });
  server.Get("/jobs", [this](const httplib::Request&, httplib::Response& res) {
    StatusOr<std::vector<Job>> jobs = store->List();
    if (!jobs.ok()) return ReplyError(res, jobs.status());
    Json list = Json::array();
    for (const Job& job : *jobs) list.push_back(JobJson(job, false));
    ReplyJson(res, 200, {{"jobs", list}});
  });
  server.Get(R"(/jobs/([^/]+))", [this](const httplib::Request& req, httplib::Response& res) {
    if (const std::optional<Job> job = FindJob(req, res)) ReplyJson(res, 200, JobJson(*job, true));
  });
  server.Delete(R"(/jobs/([^/]+))", [this](const httplib::Request& req, httplib::Response& res) {
    const std::optional<Job> before = FindJob(req, res);
    if (!before) return;
    if (IsFinished(before->state)) {
      return ReplyError(res, 409, "job " + std::to_string(before->id) + " has already " + JobStateName(before->state));
    }
    StatusOr<Job> job = store->RequestCancel(before->id);
    if (!job.ok()) return ReplyError(res, job.status());
    if (job->state == JobState::kRunning) scheduler->Cancel(job->id);
    GetLogger("service")->info("job {} ({}): cancel requested ({})", job->id, job->session, JobStateName(job->state));
    ReplyJson(res, job->state == JobState::kRunning ? 202 : 200, JobJson(*job, false));
  });
  server.Get(R"(/jobs/([^/]+)/log)", [this](const httplib::Request& req, httplib::Response& res) {
    const std::optional<Job> job = FindJob(req, res);
    if (!job) return;
    StatusOr<std::string> text = ReadTextFile(JobFilesDir(options.jobs_dir, job->id) / "log.txt");
    if (!text.ok()) return ReplyError(res, text.status());
    res.set_content(*text, "text/plain; charset=utf-8");
  });
  server.Get(R"(/jobs/([^/]+)/artifacts)", [this](const httplib::Request& req, httplib::Response& res) {
    const std::optional<Job> job = FindJob(req, res);
    if (!job) return;
    StatusOr<fs::path> dir = ArtifactDir(*job);
    Json files = Json::array();
    if (dir.ok()) {
      for (const Artifact& artifact : ListArtifacts(*dir)) {
        files.push_back({{"path", artifact.path}, {"size_bytes", artifact.size_bytes}});
      }
    } else if (dir.status().code() != StatusCode::kNotFound) {
      return ReplyError(res, dir.status());
    }
    ReplyJson(res, 200, {{"run_dir", dir.ok() ? dir->string() : ""}, {"artifacts", files}});
  });
  server.Get(R"(/jobs/([^/]+)/artifacts/(.+))", [this](const httplib::Request& req, httplib::Response& res) {
    const std::optional<Job> job = FindJob(req, res);
    if (!job) return;
    StatusOr<fs::path> dir = ArtifactDir(*job);
    if (!dir.ok()) return ReplyError(res, dir.status());
    StatusOr<fs::path> file = ResolveArtifact(*dir, req.matches[2]);
    if (!file.ok()) return ReplyError(res, file.status());
    auto in = std::make_shared<std::ifstream>(*file, std::ios::binary);
    std::error_code ec;
    const uint64_t size = fs::file_size(*file, ec);
    if (!*in || ec) return ReplyError(res, 500, "cannot read artifact " + std::string(req.matches[2]));
    res.set_content_provider(size, ContentTypeFor(*file), [in](size_t offset, size_t length, httplib::DataSink& sink) {
      char buffer[64 * 1024];
      in->seekg(static_cast<std::streamoff>(offset));
      in->read(buffer, static_cast<std::streamsize>(std::min(length, sizeof buffer)));
      if (in->gcount() <= 0) return false;
      return sink.write(buffer, static_cast<size_t>(in->gcount()));
    });
  });
}

ProcessingService::ProcessingService(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

ProcessingService::~ProcessingService() {
  Stop();
}

StatusOr<std::unique_ptr<ProcessingService>> ProcessingService::Start(ServiceOptions options) {
  M23_RETURN_IF_ERROR(options.Check());
  auto impl = std::make_unique<Impl>();
  std::error_code ec;
  impl->root = fs::canonical(options.root, ec);
  if (ec) return InvalidInput("root: cannot resolve " + options.root.string() + ": " + ec.message());
  if (options.executor == "slurm" && !options.slurm.command.empty()) options.processor = options.slurm.command;
  if (options.processor.empty()) {
    options.processor = fs::read_symlink("/proc/self/exe", ec);
    if (ec) return IoError("processor: cannot find this executable (/proc/self/exe): " + ec.message());
  }
  options.processor = fs::absolute(options.processor);
  if (options.db_path.empty()) options.db_path = impl->root / ".merge23d-serve.sqlite";
  if (options.jobs_dir.empty()) options.jobs_dir = impl->root / ".merge23d-serve-jobs";
  options.jobs_dir = fs::absolute(options.jobs_dir);
  M23_RETURN_IF_ERROR(EnsureDirectory(options.jobs_dir));
  M23_ASSIGN_OR_RETURN(impl->address, ParseListenAddress(options.listen));
  impl->options = options;
  auto log = GetLogger("service");

  M23_ASSIGN_OR_RETURN(impl->db_lock, DatabaseLock::Acquire(options.db_path));
  M23_ASSIGN_OR_RETURN(impl->store, JobStore::Open(options.db_path));
  M23_ASSIGN_OR_RETURN(const int requeued, impl->store->RecoverInterrupted());
  if (requeued > 0) log->info("{} job(s) left running by the previous service are queued again", requeued);

  impl->Routes();
  if (impl->address.port == 0) {
    impl->address.port = impl->server.bind_to_any_port(impl->address.host);
    if (impl->address.port < 0) return IoError("listen: cannot bind " + options.listen);
  } else if (!impl->server.bind_to_port(impl->address.host, impl->address.port)) {
    return IoError("listen: cannot bind " + options.listen + " (in use? not an address of this machine?)");
  }
  SchedulerOptions scheduling{options.processor, options.jobs_dir, options.workers, options.cancel_grace_ms,
                              options.poll_interval_ms};
  if (options.executor == "slurm") {
    impl->slurm = MakeSlurmCommands(options.slurm.command_timeout_ms);
    scheduling.executor = "slurm";
    scheduling.slurm = options.slurm;
    scheduling.slurm_client = impl->slurm.get();
    scheduling.slurm_poll_ms = options.slurm_poll_ms;
  }
  impl->scheduler = std::make_unique<Scheduler>(impl->store.get(), std::move(scheduling));
  impl->listener = std::thread([impl = impl.get()] {
    impl->server.listen_after_bind();
    impl->listener_done = true;
  });
  // httplib's stop() does nothing before the accept loop runs: wait for it, so that a Stop()
  // right after Start() cannot be lost.
  while (!impl->server.is_running() && !impl->listener_done) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  auto service = std::unique_ptr<ProcessingService>(new ProcessingService(std::move(impl)));
  log->info("listening on {} (sessions under {}, {} worker(s) {}, processor {}{})", service->url(),
            service->impl_->root.string(), options.workers,
            options.executor == "slurm" ? "following Slurm jobs" : "running processors here",
            options.processor.string(), options.token.empty() ? "" : ", bearer token required");
  return service;
}

int ProcessingService::port() const {
  return impl_->address.port;
}

std::string ProcessingService::url() const {
  const std::string& host = impl_->address.host;
  return "http://" + (host.find(':') != std::string::npos ? "[" + host + "]" : host) + ":" + std::to_string(port()) +
         "/";
}

void ProcessingService::Stop() {
  std::lock_guard lock(impl_->stop_mutex);
  if (impl_->stopped) return;
  impl_->stopped = true;
  impl_->server.stop();
  if (impl_->listener.joinable()) impl_->listener.join();
  if (impl_->scheduler) impl_->scheduler->Stop();
  GetLogger("service")->info("stopped");
}

}  // namespace m23
