// The session's append-only journal (journal.jsonl): one JSON object per line, each line written
// with a single write() and fsynced before the step it records counts as done
// (docs/session-format.md, "Journal").
//
// A crash can only damage the last line (a write cut short, or a tail of zeros after a power
// cut): ReadJournal ignores a last line that does not parse and reports it; any other line that
// does not parse is corruption, an error naming the line.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "core/json.h"
#include "core/status.h"

namespace m23 {

/// What ReadJournal found.
struct JournalContents {
  std::vector<Json> entries;      ///< The complete lines, parsed, in order.
  std::vector<int> line_numbers;  ///< The 1-based line number of each entry (for messages).
  bool torn_tail = false;         ///< Whether a damaged last line was ignored.
  int64_t valid_bytes = 0;        ///< Bytes of the file up to the end of the last complete line.
};

/// Reads a journal. A missing file reads as empty; a line other than the last that is not a JSON
/// object is InvalidInput "journal.jsonl: line N: ...".
StatusOr<JournalContents> ReadJournal(const std::filesystem::path& path);

/// Appends lines to a journal: each Append() is one write() of the whole line and an fsync.
class JournalWriter {
 public:
  /// Opens `path` for appending, creating it when missing (and syncing its folder then). When
  /// `truncate_to` is not negative the file is first cut to that many bytes (dropping a torn last
  /// line before new lines are appended to it).
  static StatusOr<JournalWriter> Open(const std::filesystem::path& path, int64_t truncate_to = -1);

  JournalWriter(JournalWriter&& other) noexcept;
  JournalWriter& operator=(JournalWriter&& other) noexcept;
  JournalWriter(const JournalWriter&) = delete;
  JournalWriter& operator=(const JournalWriter&) = delete;
  ~JournalWriter();

  /// Writes `entry` as one line (compact JSON and '\n') and fsyncs it. IoError naming the file
  /// when the write is short or the sync fails.
  Status Append(const Json& entry);

  const std::filesystem::path& path() const { return path_; }

 private:
  JournalWriter(std::filesystem::path path, int fd) : path_(std::move(path)), fd_(fd) {}

  std::filesystem::path path_;
  int fd_ = -1;
};

}  // namespace m23
