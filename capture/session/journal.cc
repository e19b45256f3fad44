#include "capture/session/journal.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "core/file_util.h"

namespace m23 {
namespace fs = std::filesystem;

StatusOr<JournalContents> ReadJournal(const fs::path& path) {
  JournalContents contents;
  std::error_code ec;
  if (!fs::exists(path, ec)) return contents;
  M23_ASSIGN_OR_RETURN(const std::string text, ReadTextFile(path));
  const std::string name = path.filename().string();
  size_t start = 0;
  int line_number = 0;
  while (start < text.size()) {
    ++line_number;
    const size_t newline = text.find('\n', start);
    const bool last = newline == std::string::npos || newline + 1 == text.size();
    const std::string line = text.substr(start, newline == std::string::npos ? std::string::npos : newline - start);
    Json entry = Json::parse(line, nullptr, /*allow_exceptions=*/false);
    // A line without its newline was cut short by a crash, even when what is there parses.
    const bool complete = newline != std::string::npos && entry.is_object();
    if (!complete) {
      if (last) {
        contents.torn_tail = true;
        break;
      }
      return InvalidInput(name + ": line " + std::to_string(line_number) +
                          ": not a JSON object (the journal is corrupted before its last line)");
    }
    contents.entries.push_back(std::move(entry));
    contents.line_numbers.push_back(line_number);
    start = newline + 1;
    contents.valid_bytes = static_cast<int64_t>(start);
  }
  return contents;
}

StatusOr<JournalWriter> JournalWriter::Open(const fs::path& path, int64_t truncate_to) {
  std::error_code ec;
  const bool existed = fs::exists(path, ec);
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd < 0) return IoError(path.string() + ": cannot open the journal: " + std::strerror(errno));
  JournalWriter writer(path, fd);
  if (truncate_to >= 0) {
    if (::ftruncate(fd, truncate_to) != 0 || ::fsync(fd) != 0) {
      return IoError(path.string() + ": cannot drop the torn last line: " + std::strerror(errno));
    }
  }
  if (!existed) M23_RETURN_IF_ERROR(SyncDirectory(path.parent_path()));
  return writer;
}

JournalWriter::JournalWriter(JournalWriter&& other) noexcept : path_(std::move(other.path_)), fd_(other.fd_) {
  other.fd_ = -1;
}

JournalWriter& JournalWriter::operator=(JournalWriter&& other) noexcept {
  if (this != &other) {
    if (fd_ >= 0) ::close(fd_);
    path_ = std::move(other.path_);
    fd_ = other.fd_;
    other.fd_ = -1;
  }
  return *this;
}

JournalWriter::~JournalWriter() {
  if (fd_ >= 0) ::close(fd_);
}

Status JournalWriter::Append(const Json& entry) {
  M23_CHECK(fd_ >= 0) << "Append on a closed journal";
  const std::string line = DumpJson(entry) + "\n";
  // One write() per line: a crash leaves the line whole or cut short at the end of the file,
  // never interleaved with another. A short write without an error (disk full) is an error too.
  ssize_t written;
  do {
    written = ::write(fd_, line.data(), line.size());
  } while (written < 0 && errno == EINTR);
  if (written < 0) return IoError(path_.string() + ": journal write failed: " + std::strerror(errno));
  if (static_cast<size_t>(written) != line.size()) {
    return IoError(path_.string() + ": journal write cut short (" + std::to_string(written) + " of " +
                   std::to_string(line.size()) + " bytes; disk full?)");
  }
  if (::fdatasync(fd_) != 0) return IoError(path_.string() + ": journal fsync failed: " + std::strerror(errno));
  return Status::Ok();
}

}  // namespace m23
