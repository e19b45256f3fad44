#include "tests/testing/webdriver.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <httplib.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <thread>

#include "core/base64.h"
#include "tests/testing/testing.h"

namespace m23::testing {
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

constexpr char kChromium[] = "/usr/bin/chromium";
constexpr char kChromeDriver[] = "/usr/bin/chromedriver";
// W3C WebDriver's key of an element reference.
constexpr char kElementKey[] = "element-6066-11e4-a52e-4f735466cecf";

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// A loopback port nobody listens on now.
int FreePort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t length = sizeof address;
  int port = -1;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof address) == 0 &&
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length) == 0) {
    port = ntohs(address.sin_port);
  }
  ::close(fd);
  return port;
}

}  // namespace

std::string BrowserMissing() {
  for (const char* tool : {kChromium, kChromeDriver}) {
    if (::access(tool, X_OK) != 0) return std::string(tool) + " is not installed (scripts/install-deps installs it)";
  }
  return {};
}

StatusOr<std::unique_ptr<Browser>> Browser::Start(int width, int height) {
  if (const std::string missing = BrowserMissing(); !missing.empty()) return NotFound(missing);
  std::unique_ptr<Browser> browser(new Browser());
  browser->dir_ = MakeTempDir("browser");
  const int port = FreePort();
  if (port <= 0) return IoError("no free loopback port for chromedriver");
  const fs::path log = browser->dir_ / "chromedriver.log";
  browser->driver_pid_ = ::fork();
  if (browser->driver_pid_ < 0) return IoError("fork failed");
  if (browser->driver_pid_ == 0) {
    const int out = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(out, 1);
    ::dup2(out, 2);
    const std::string port_arg = "--port=" + std::to_string(port);
    ::execl(kChromeDriver, kChromeDriver, port_arg.c_str(), "--allowed-ips=127.0.0.1", nullptr);
    _exit(127);
  }
  browser->client_ = std::make_unique<httplib::Client>("127.0.0.1", port);
  browser->client_->set_read_timeout(60, 0);
  const Clock::time_point start = Clock::now();
  for (;;) {
    httplib::Result ready = browser->client_->Get("/status");
    if (ready && ready->status == 200 &&
        Json::parse(ready->body, nullptr, false).value("value", Json::object()).value("ready", false)) {
      break;
    }
    if (SecondsSince(start) > 20) return IoError("chromedriver did not answer in 20 s; its log: " + log.string());
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  const Json args = {"--headless=new",
                     "--no-sandbox",  // as root, as CI runs
                     "--disable-gpu",
                     "--enable-unsafe-swiftshader",  // software WebGL (the report's viewer): our own pages only
                     "--disable-dev-shm-usage",
                     "--no-first-run",
                     "--user-data-dir=" + (browser->dir_ / "profile").string(),
                     "--window-size=" + std::to_string(width) + "," + std::to_string(height)};
  const Json capabilities = {{"capabilities",
                              {{"alwaysMatch",
                                {{"browserName", "chrome"},
                                 {"goog:chromeOptions", {{"binary", kChromium}, {"args", args}}},
                                 {"goog:loggingPrefs", {{"browser", "ALL"}}}}}}}};
  M23_ASSIGN_OR_RETURN(const Json session, browser->Call("POST", "/session", capabilities));
  browser->session_ = session.value("sessionId", "");
  if (browser->session_.empty()) return IoError("chromedriver gave no session: " + session.dump());
  return browser;
}

Browser::~Browser() {
  if (!session_.empty() && client_) client_->Delete(("/session/" + session_).c_str());
  if (driver_pid_ > 0) {
    ::kill(driver_pid_, SIGTERM);
    int status = 0;
    ::waitpid(driver_pid_, &status, 0);
  }
}

StatusOr<Json> Browser::Call(const std::string& method, const std::string& path, const Json& body) {
  // "/session" makes the session; every other path is the session's.
  const std::string full = path == "/session" ? path : "/session/" + session_ + path;
  httplib::Result res = method == "GET"      ? client_->Get(full.c_str())
                        : method == "DELETE" ? client_->Delete(full.c_str())
                                             : client_->Post(full.c_str(), body.dump(), "application/json");
  if (!res) return IoError("chromedriver " + method + " " + full + ": " + httplib::to_string(res.error()));
  const Json answer = Json::parse(res->body, nullptr, false);
  if (answer.is_discarded()) return IoError("chromedriver " + full + ": not JSON: " + res->body.substr(0, 200));
  const Json value = answer.value("value", Json());
  if (res->status != 200) {
    const std::string error = value.is_object() ? value.value("error", "") : "";
    const std::string message = value.is_object() ? value.value("message", "") : res->body;
    if (error == "no such element") return NotFound(message);
    return Failed("chromedriver " + method + " " + full + ": " + error + ": " + message.substr(0, 400));
  }
  return value;
}

Status Browser::Navigate(const std::string& url) {
  return Call("POST", "/url", {{"url", url}}).status();
}

StatusOr<std::string> Browser::Title() {
  M23_ASSIGN_OR_RETURN(const Json title, Call("GET", "/title"));
  return title.get<std::string>();
}

StatusOr<std::string> Browser::Find(const std::string& css) {
  M23_ASSIGN_OR_RETURN(const Json element, Call("POST", "/element", {{"using", "css selector"}, {"value", css}}));
  return element.value(kElementKey, "");
}

StatusOr<std::string> Browser::WaitFor(const std::string& css, double timeout_s) {
  const Clock::time_point start = Clock::now();
  for (;;) {
    StatusOr<std::string> found = Find(css);
    if (found.ok() || found.status().code() != StatusCode::kNotFound) return found;
    if (SecondsSince(start) > timeout_s)
      return NotFound("no element '" + css + "' after " + std::to_string(timeout_s) + " s");
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
}

Status Browser::Click(const std::string& element) {
  return Call("POST", "/element/" + element + "/click").status();
}

Status Browser::Type(const std::string& element, const std::string& text) {
  return Call("POST", "/element/" + element + "/value", {{"text", text}}).status();
}

StatusOr<Json> Browser::Execute(const std::string& script, const Json& args) {
  return Call("POST", "/execute/sync", {{"script", script}, {"args", args}});
}

Status Browser::WaitUntil(const std::string& script, double timeout_s) {
  const Clock::time_point start = Clock::now();
  for (;;) {
    M23_ASSIGN_OR_RETURN(const Json value, Execute(script));
    if (value.is_boolean() && value.get<bool>()) return Status::Ok();
    if (SecondsSince(start) > timeout_s) return Failed("not true after " + std::to_string(timeout_s) + " s: " + script);
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
}

StatusOr<std::vector<Json>> Browser::ConsoleLog() {
  // ChromeDriver's log endpoint (not W3C; under /se/ since ChromeDriver 75, before that /log).
  StatusOr<Json> entries = Call("POST", "/se/log", {{"type", "browser"}});
  if (!entries.ok()) entries = Call("POST", "/log", {{"type", "browser"}});
  if (!entries.ok()) return entries.status();
  std::vector<Json> lines;
  for (const Json& entry : *entries)
    lines.push_back({{"level", entry.value("level", "")}, {"message", entry.value("message", "")}});
  return lines;
}

StatusOr<std::string> Browser::Screenshot() {
  M23_ASSIGN_OR_RETURN(const Json png, Call("GET", "/screenshot"));
  return FromBase64(png.get<std::string>());
}

}  // namespace m23::testing
