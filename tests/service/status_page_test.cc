// The status page of `merge23d serve` in a real browser (headless Chromium through ChromeDriver,
// label `browser`): a service with a token and the fake processor; the page asks for the token,
// submits a run with its form, shows its progress, cancels another run with its button, links
// the finished run's report (followed with the page's cookie) and the session's thumbnail, and
// shows a session name that looks like HTML as text. The browser's console stays free of errors.
#include <gtest/gtest.h>

#include <regex>

#include "tests/service/server_fixture.h"
#include "tests/testing/webdriver.h"

namespace m23 {
namespace {

#define ASSERT_OK(expr)                                               \
  do {                                                                \
    const ::m23::Status _status = (expr);                             \
    ASSERT_TRUE(_status.ok()) << #expr << ": " << _status.ToString(); \
  } while (0)

class StatusPageTest : public ServerTest {
 protected:
  // The console's errors so far (each read empties the browser's log).
  void CollectConsole(testing::Browser& browser) {
    StatusOr<std::vector<Json>> lines = browser.ConsoleLog();
    ASSERT_TRUE(lines.ok()) << lines.status().ToString();
    for (const Json& line : *lines) {
      std::printf("console %s: %s\n", line["level"].get<std::string>().c_str(),
                  line["message"].get<std::string>().c_str());
      if (line["level"] == "SEVERE") console_errors_.push_back(line["message"]);
    }
  }
  // Submits `params` for `session` through the page's form; the job id it reports.
  int64_t SubmitThroughThePage(testing::Browser& browser, const std::string& session, const std::string& params) {
    auto option = browser.WaitFor("#session option[value='" + session + "']", 10);
    EXPECT_TRUE(option.ok()) << option.status().ToString();
    if (!option.ok()) return -1;
    EXPECT_TRUE(browser.Click(*option).ok());
    auto box = browser.Find("#params");
    EXPECT_TRUE(box.ok());
    EXPECT_TRUE(browser.Execute("document.getElementById('params').value = ''; return true;").ok());
    EXPECT_TRUE(browser.Type(*box, params).ok());
    const StatusOr<Json> before = browser.Execute("return document.getElementById('submit-result').textContent;");
    auto button = browser.Find("#submit");
    EXPECT_TRUE(button.ok());
    EXPECT_TRUE(browser.Click(*button).ok());
    const std::string changed = "const t = document.getElementById('submit-result').textContent; return t !== " +
                                Json(before.ok() ? before->get<std::string>() : "").dump() + " && t.length > 0;";
    EXPECT_TRUE(browser.WaitUntil(changed, 10).ok());
    const StatusOr<Json> result = browser.Execute("return document.getElementById('submit-result').textContent;");
    EXPECT_TRUE(result.ok());
    std::smatch match;
    const std::string text = result.ok() ? result->get<std::string>() : "";
    EXPECT_TRUE(std::regex_match(text, match, std::regex(R"(job (\d+) queued)"))) << text;
    return match.size() == 2 ? std::stoll(match[1]) : -1;
  }
  static std::string Row(int64_t id) { return "document.querySelector('tr[data-job=\"" + std::to_string(id) + "\"]')"; }

  std::vector<std::string> console_errors_;
};

TEST_F(StatusPageTest, SubmitProgressCancelAndReportLinkInARealBrowser) {
  if (const std::string missing = testing::BrowserMissing(); !missing.empty()) GTEST_SKIP() << missing;
  MakeSession(root_ / "lab" / "<b>bold</b>");  // a name that must be shown as text
  token_ = "page-token-7";
  ServiceOptions options = Options();
  options.token = token_;
  StartService(options);
  auto started = testing::Browser::Start();
  ASSERT_TRUE(started.ok()) << started.status().ToString();
  testing::Browser& browser = **started;

  // The page loads without the token and asks for it.
  ASSERT_OK(browser.Navigate(service_->url()));
  auto token_box = browser.WaitFor("#token-form:not([hidden]) #token", 10);
  ASSERT_TRUE(token_box.ok()) << token_box.status().ToString();
  ASSERT_OK(browser.Type(*token_box, token_));
  auto use = browser.Find("#token-form button");
  ASSERT_TRUE(use.ok());
  ASSERT_OK(browser.Click(*use));
  ASSERT_OK(browser.WaitUntil("return document.querySelectorAll('#session option').length === 5;", 10));
  ASSERT_OK(browser.WaitUntil("return document.querySelectorAll('#sessions tbody tr').length === 5;", 10));
  // The HTML-looking session name is text, not markup.
  const StatusOr<Json> bold = browser.Execute(
      "return [document.querySelectorAll('#sessions b, #session b').length, "
      "Array.from(document.querySelectorAll('#sessions td')).some(td => td.textContent === "
      "'lab/<b>bold</b>')];");
  ASSERT_TRUE(bold.ok());
  EXPECT_EQ(*bold, Json({0, true})) << bold->dump();

  // Submit: the run shows its progress as it goes, then succeeds.
  const int64_t first = SubmitThroughThePage(browser, "lab/s2", R"({"fake": {"step_ms": 700}})");
  ASSERT_GT(first, 0);
  ASSERT_OK(
      browser.WaitUntil("const r = " + Row(first) +
                            "; return !!r && r.className === 'running' && r.querySelector('progress').value > 0 && "
                            "/^(ps|report) [23]\\/3$/.test(r.querySelector('.step').textContent);",
                        15));
  EXPECT_EQ(GetJob(first)["session"], "lab/s2");

  // Cancel: a second run, stopped with its row's button while it runs.
  const int64_t second = SubmitThroughThePage(browser, "lab/s3", R"({"fake": {"step_ms": 20000}})");
  ASSERT_GT(second, 0);
  ASSERT_OK(browser.WaitUntil("const r = " + Row(second) + "; return !!r && r.className === 'running';", 20));
  auto cancel = browser.Find("tr[data-job='" + std::to_string(second) + "'] button.cancel");
  ASSERT_TRUE(cancel.ok()) << cancel.status().ToString();
  ASSERT_OK(browser.Click(*cancel));
  ASSERT_OK(browser.WaitUntil("const r = " + Row(second) +
                                  "; return r.className === 'cancelled' && "
                                  "!r.querySelector('button.cancel');",
                              15));
  EXPECT_EQ(GetJob(second)["state"], "cancelled");
  EXPECT_EQ(GetJob(first)["state"], "succeeded");  // one worker: the first ran to its end before

  // The finished run's report: linked from its row and from its session, with a thumbnail.
  ASSERT_OK(browser.WaitUntil("const r = " + Row(first) + "; return !!r && !!r.querySelector('a.report');", 10));
  ASSERT_OK(
      browser.WaitUntil("const img = document.querySelector('tr[data-session=\"lab/s2\"] img.thumb'); "
                        "return !!img && img.complete && img.naturalWidth === 1;",
                        10));
  CollectConsole(browser);
  auto report = browser.Find("tr[data-session='lab/s2'] a.report");
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  ASSERT_OK(browser.Click(*report));
  ASSERT_OK(browser.WaitUntil("return document.title === 'fake report of s2';", 10));
  ASSERT_OK(browser.WaitUntil(
      "const img = document.querySelector('img'); return img.complete && img.naturalWidth === 1;", 10));
  CollectConsole(browser);
  EXPECT_TRUE(console_errors_.empty()) << Json(console_errors_).dump(2);
}

}  // namespace
}  // namespace m23
