// RunCommand: output and exit status, a command not on PATH, a deadline that kills; ShellQuote
// read back by a real shell.
#include "core/subprocess.h"

#include <gtest/gtest.h>

#include <chrono>

namespace m23 {
namespace {

using std::chrono::milliseconds;

TEST(RunCommand, CapturesBothStreamsAndTheExitStatus) {
  const auto out = RunCommand({"sh", "-c", "echo to-out; echo to-err >&2; exit 3"}, milliseconds(10000));
  ASSERT_TRUE(out.ok()) << out.status().ToString();
  EXPECT_EQ(out->exit_code, 3);
  EXPECT_EQ(out->out, "to-out\n");
  EXPECT_EQ(out->err, "to-err\n");
}

TEST(RunCommand, MissingCommandAndDeadline) {
  const auto missing = RunCommand({"no-such-command-m23"}, milliseconds(10000));
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("no-such-command-m23: command not found on PATH"), std::string::npos);

  const auto start = std::chrono::steady_clock::now();
  const auto slow = RunCommand({"sleep", "30"}, milliseconds(300));
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(slow.status().code(), StatusCode::kTimeout);
  EXPECT_NE(slow.status().message().find("sleep 30: no answer within 300 ms"), std::string::npos)
      << slow.status().message();
  EXPECT_LT(seconds, 10.0);  // killed, not waited for (30 s)
}

TEST(ShellQuote, AShellReadsTheSameWordsBack) {
  const std::vector<std::string> words = {"plain", "with space", "it's", "$HOME", "a\"b", "semi;colon", "*"};
  std::string script = "for w in " + ShellQuote(words) + "; do printf '%s|' \"$w\"; done";
  const auto out = RunCommand({"sh", "-c", script}, milliseconds(10000));
  ASSERT_TRUE(out.ok()) << out.status().ToString();
  EXPECT_EQ(out->out, "plain|with space|it's|$HOME|a\"b|semi;colon|*|");
  EXPECT_EQ(ShellQuote(std::string("plain/path-1.ply")), "plain/path-1.ply");
}

}  // namespace
}  // namespace m23
