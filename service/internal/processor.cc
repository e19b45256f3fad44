#include "service/internal/processor.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

namespace m23 {
namespace fs = std::filesystem;
namespace {

// Splits complete lines off the front of `buffer`, calling `on_line` for each.
void TakeLines(std::string* buffer, const std::function<void(const std::string&)>& on_line) {
  size_t start = 0;
  for (size_t newline; (newline = buffer->find('\n', start)) != std::string::npos; start = newline + 1) {
    on_line(buffer->substr(start, newline - start));
  }
  buffer->erase(0, start);
}

void CloseFd(int* fd) {
  if (*fd >= 0) ::close(*fd);
  *fd = -1;
}

// In the child, between fork and exec: only async-signal-safe calls.
[[noreturn]] void ExecChild(char* const* argv, pid_t parent, int stdin_fd, int stdout_fd, int log_fd) {
  ::setpgid(0, 0);
  ::prctl(PR_SET_PDEATHSIG, SIGTERM);
  if (::getppid() != parent) ::_exit(127);  // the parent died before prctl took effect
  sigset_t none;
  sigemptyset(&none);
  ::sigprocmask(SIG_SETMASK, &none, nullptr);
  for (const int signal : {SIGPIPE, SIGTERM, SIGINT, SIGHUP}) ::signal(signal, SIG_DFL);
  if (::dup2(stdin_fd, 0) < 0 || ::dup2(stdout_fd, 1) < 0 || ::dup2(log_fd, 2) < 0) ::_exit(127);
  ::syscall(SYS_close_range, 3u, ~0u, 0u);
  ::execv(argv[0], argv);
  const char* reason = std::strerror(errno);
  const char prefix[] = "merge23d serve: cannot run the processor: ";
  (void)!::write(2, prefix, sizeof prefix - 1);
  (void)!::write(2, reason, std::strlen(reason));
  (void)!::write(2, "\n", 1);
  ::_exit(127);
}

}  // namespace

std::vector<std::string> ProcessorCommand::Argv() const {
  std::vector<std::string> argv = {processor.string(), "process", session_dir.string()};
  if (!steps.empty()) {
    std::string joined;
    for (const std::string& step : steps) joined += (joined.empty() ? "" : ",") + step;
    argv.insert(argv.end(), {"--steps", joined});
  }
  if (!config_file.empty()) argv.insert(argv.end(), {"--config", config_file.string()});
  argv.push_back("--json");
  return argv;
}

bool ProcessorOutcome::succeeded() const {
  // A processor's output is not trusted to have the right types: no get<> that could throw.
  return exit_code == 0 && result.is_object() && result.contains("status") && result["status"] == "ok";
}

std::string ProcessorOutcome::Describe() const {
  std::string text;
  if (exit_code) {
    text = "the processor exited with status " + std::to_string(*exit_code);
  } else if (signal != 0) {
    text = "the processor was killed by signal " + std::to_string(signal) + " (" + strsignal(signal) + ")";
  }
  if (!result.is_object()) {
    text += "; it printed no JSON result";
  } else {
    if (result.contains("status")) text += "; status " + DumpJson(result["status"]);
    if (result.contains("message") && result["message"].is_string()) {
      text += ": " + result["message"].get<std::string>();
    }
  }
  return text;
}

StatusOr<std::unique_ptr<ProcessorRun>> ProcessorRun::Start(const ProcessorCommand& command) {
  const std::vector<std::string> args = command.Argv();
  std::vector<char*> argv;
  for (const std::string& arg : args) argv.push_back(const_cast<char*>(arg.c_str()));
  argv.push_back(nullptr);

  auto run = std::unique_ptr<ProcessorRun>(new ProcessorRun);
  int log_write = ::open(command.log_file.c_str(), O_WRONLY | O_APPEND | O_CREAT | O_CLOEXEC, 0644);
  if (log_write < 0) return IoError(command.log_file.string() + ": cannot open the job log: " + std::strerror(errno));
  run->log_fd_ = ::open(command.log_file.c_str(), O_RDONLY | O_CLOEXEC);
  if (run->log_fd_ < 0 || ::lseek(run->log_fd_, 0, SEEK_END) < 0) {
    CloseFd(&log_write);
    return IoError(command.log_file.string() + ": cannot read the job log: " + std::strerror(errno));
  }
  int null_fd = ::open("/dev/null", O_RDONLY | O_CLOEXEC);
  int out[2];
  if (null_fd < 0 || ::pipe2(out, O_CLOEXEC) != 0) {
    CloseFd(&log_write);
    CloseFd(&null_fd);
    return IoError(std::string("cannot create the processor's stdout pipe: ") + std::strerror(errno));
  }
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid == 0) ExecChild(argv.data(), parent, null_fd, out[1], log_write);
  const int fork_errno = errno;
  CloseFd(&log_write);
  CloseFd(&null_fd);
  ::close(out[1]);
  if (pid < 0) {
    ::close(out[0]);
    return IoError(std::string("cannot start the processor (fork): ") + std::strerror(fork_errno));
  }
  ::setpgid(pid, pid);  // also here, so the group exists before any signal we send
  ::fcntl(out[0], F_SETFL, O_NONBLOCK);
  run->pid_ = pid;
  run->stdout_fd_ = out[0];
  return run;
}

ProcessorRun::~ProcessorRun() {
  if (pid_ > 0 && !exited_) {
    ::kill(-pid_, SIGKILL);
    int status = 0;
    while (::waitpid(pid_, &status, 0) < 0 && errno == EINTR) {
    }
  }
  CloseFd(&stdout_fd_);
  CloseFd(&log_fd_);
}

void ProcessorRun::SignalGroup(int signal) {
  if (pid_ > 0 && !exited_) ::kill(-pid_, signal);
}

void ProcessorRun::ReadStdout() {
  char chunk[4096];
  while (stdout_fd_ >= 0) {
    const ssize_t n = ::read(stdout_fd_, chunk, sizeof chunk);
    if (n > 0) {
      stdout_buffer_.append(chunk, static_cast<size_t>(n));
      if (stdout_buffer_.size() > (1u << 20)) stdout_buffer_.erase(0, stdout_buffer_.size() - (1u << 20));
    } else if (n == 0 || (errno != EINTR && errno != EAGAIN)) {
      CloseFd(&stdout_fd_);
    } else if (errno == EAGAIN) {
      break;
    }
  }
  TakeLines(&stdout_buffer_, [this](const std::string& line) {
    const Json parsed = Json::parse(line, nullptr, /*allow_exceptions=*/false);
    if (parsed.is_object()) outcome_.result = parsed;
  });
}

void ProcessorRun::ReadLog(const std::function<void(const std::string&)>& on_log_line) {
  char chunk[4096];
  ssize_t n;
  while ((n = ::read(log_fd_, chunk, sizeof chunk)) > 0) log_buffer_.append(chunk, static_cast<size_t>(n));
  TakeLines(&log_buffer_, on_log_line);
}

bool ProcessorRun::Poll(std::chrono::milliseconds timeout, const std::function<void(const std::string&)>& on_log_line) {
  if (exited_) return true;
  pollfd fds{stdout_fd_, POLLIN, 0};
  ::poll(&fds, 1, static_cast<int>(timeout.count()));  // fd -1 is ignored: a plain sleep
  ReadStdout();
  ReadLog(on_log_line);
  // Wait without reaping first: the zombie keeps the group's id reserved while the rest of the
  // group (anything the processor left behind) is killed.
  siginfo_t info{};
  if (::waitid(P_PID, static_cast<id_t>(pid_), &info, WEXITED | WNOHANG | WNOWAIT) != 0 || info.si_pid != pid_) {
    return false;
  }
  ::kill(-pid_, SIGKILL);
  int status = 0;
  while (::waitpid(pid_, &status, 0) < 0 && errno == EINTR) {
  }
  exited_ = true;
  if (WIFEXITED(status)) outcome_.exit_code = WEXITSTATUS(status);
  if (WIFSIGNALED(status)) outcome_.signal = WTERMSIG(status);
  ReadStdout();
  if (!stdout_buffer_.empty()) {  // a last line without its newline
    stdout_buffer_ += '\n';
    ReadStdout();
  }
  ReadLog(on_log_line);
  if (!log_buffer_.empty()) on_log_line(log_buffer_);
  log_buffer_.clear();
  return true;
}

std::vector<std::string> ReadLogTail(const fs::path& path, int max_lines) {
  constexpr std::streamoff kMaxBytes = 64 * 1024;
  std::ifstream in(path, std::ios::binary);
  if (!in) return {};
  in.seekg(0, std::ios::end);
  const std::streamoff size = in.tellg();
  const std::streamoff start = size > kMaxBytes ? size - kMaxBytes : 0;
  in.seekg(start);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::vector<std::string> lines;
  std::istringstream stream(text);
  for (std::string line; std::getline(stream, line);) lines.push_back(line);
  if (start > 0 && !lines.empty()) lines.erase(lines.begin());  // probably cut in the middle
  if (lines.size() > static_cast<size_t>(max_lines)) lines.erase(lines.begin(), lines.end() - max_lines);
  return lines;
}

}  // namespace m23
