// A headless Chromium driven through ChromeDriver's W3C WebDriver HTTP API, for the tests
// labelled `browser` (Debian's chromium and chromium-driver, installed by scripts/install-deps).
// The test starts its own ChromeDriver on a free loopback port and stops it; the browser runs
// headless with a profile in a temporary folder.
#pragma once

#include <sys/types.h>

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/json.h"
#include "core/status.h"

namespace httplib {
class Client;
}

namespace m23::testing {

/// Why the browser tests cannot run here (no chromium or chromedriver), or empty when they can.
std::string BrowserMissing();

class Browser {
 public:
  /// Starts ChromeDriver and a headless Chromium session (window `width` x `height`).
  static StatusOr<std::unique_ptr<Browser>> Start(int width = 1280, int height = 900);
  ~Browser();  // ends the session, stops ChromeDriver
  Browser(const Browser&) = delete;
  Browser& operator=(const Browser&) = delete;

  Status Navigate(const std::string& url);
  StatusOr<std::string> Title();
  /// The first element matching `css`, as WebDriver's element id; NotFound when there is none.
  StatusOr<std::string> Find(const std::string& css);
  /// Waits up to `timeout_s` for an element matching `css`.
  StatusOr<std::string> WaitFor(const std::string& css, double timeout_s);
  Status Click(const std::string& element);
  Status Type(const std::string& element, const std::string& text);
  /// Runs `script` (a function body; `arguments` holds `args`) in the page and returns its value.
  StatusOr<Json> Execute(const std::string& script, const Json& args = Json::array());
  /// Waits up to `timeout_s` for `script` to return true.
  Status WaitUntil(const std::string& script, double timeout_s);
  /// The browser's console messages since the last call: {"level", "message"} each.
  StatusOr<std::vector<Json>> ConsoleLog();
  /// A PNG screenshot of the window (its bytes).
  StatusOr<std::string> Screenshot();

 private:
  Browser() = default;
  StatusOr<Json> Call(const std::string& method, const std::string& path, const Json& body = Json::object());
  pid_t driver_pid_ = -1;
  std::filesystem::path dir_;
  std::unique_ptr<httplib::Client> client_;
  std::string session_;
};

}  // namespace m23::testing
