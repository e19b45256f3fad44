// Files: reading whole files, and writing them so that a partial file never looks complete.
#pragma once

#include <filesystem>
#include <functional>
#include <string>
#include <string_view>

#include "core/status.h"

namespace m23 {

/// NotFound "<path>: no such file" when nothing is there; IoError with the reason when the
/// path cannot be looked at (e.g. "Permission denied" on a folder on the way); Ok otherwise.
Status CheckExists(const std::filesystem::path& path);

/// Reads a whole file. NotFound when it does not exist; IoError when it cannot be read.
StatusOr<std::string> ReadTextFile(const std::filesystem::path& path);

/// The offset of the first control character (a byte below 0x20) of `text` that is not in
/// `allowed`, or npos. Text formats read by two parsers (ours checks, a library reads) refuse
/// them: one parser may end a word or line at such a byte where the other does not.
size_t FindControlCharacter(std::string_view text, std::string_view allowed);

/// Where the shared real data is: $M23_SHARED_DATA_DIR, else ../shared/data (beside a checkout,
/// relative to the working directory). The folder may be absent; callers check.
std::filesystem::path SharedDataDir();

/// Bytes an unprivileged process may still write on the filesystem holding `path` (statvfs);
/// IoError naming the path when it cannot be read.
StatusOr<uint64_t> FreeBytes(const std::filesystem::path& path);

/// Creates `dir` and its parents when missing; IoError naming the directory otherwise.
Status EnsureDirectory(const std::filesystem::path& dir);

/// Checks, before a command writes or deletes under `path`, that it stays inside `root` (the
/// session, or the service's ROOT, that the user named): `path`'s real location (every symlink
/// on the way resolved; it need not exist yet) lies under `root`'s, and so does every symlink
/// found under `path` (not followed). InvalidInput naming the link and where it leads otherwise.
Status CheckConfinedTo(const std::filesystem::path& root, const std::filesystem::path& path);

/// A temporary name beside a final path: write there, then Commit() renames it into place.
/// Until Commit() succeeds the final path is untouched; a destroyed, uncommitted AtomicOutput
/// removes its temporary file, so a crash or an error never leaves a half-written file that
/// looks complete under the final name.
class AtomicOutput {
 public:
  explicit AtomicOutput(std::filesystem::path final_path);
  ~AtomicOutput();
  AtomicOutput(const AtomicOutput&) = delete;
  AtomicOutput& operator=(const AtomicOutput&) = delete;

  /// Where to write (same directory and extension as the final path, so writers that pick a
  /// format by extension still work).
  const std::filesystem::path& temp_path() const { return temp_path_; }
  const std::filesystem::path& final_path() const { return final_path_; }

  /// fsyncs the temporary file and renames it onto the final path.
  Status Commit();

 private:
  std::filesystem::path final_path_;
  std::filesystem::path temp_path_;
  bool committed_ = false;
};

/// The outputs of one run of a command, written under a temporary folder and moved into place by
/// Commit() only once the run has succeeded, so that a failed run never replaces or mixes with a
/// good run's outputs. Destroyed uncommitted (an error, an exception), it removes what it wrote.
class StagedOutputDir {
 public:
  enum class Mode {
    /// The folder belongs to the command (a session's calib/): the new one replaces it whole, so
    /// nothing of an older run stays beside the new outputs. Staged in a sibling folder.
    kReplaceFolder,
    /// The folder was named by the user (`--out DIR`) and may hold other files: each output
    /// (file or folder) replaces its namesake by a rename; other entries stay. Staged inside.
    kReplaceEntries,
  };
  static StatusOr<StagedOutputDir> Make(const std::filesystem::path& final_dir, Mode mode);
  StagedOutputDir(StagedOutputDir&& other) noexcept;
  StagedOutputDir& operator=(StagedOutputDir&&) = delete;
  StagedOutputDir(const StagedOutputDir&) = delete;
  ~StagedOutputDir();

  /// Where to write.
  const std::filesystem::path& path() const { return staging_; }
  const std::filesystem::path& final_dir() const { return final_; }
  /// Moves the outputs into place (fsyncing the folders); IoError naming what could not move.
  Status Commit();
  /// kReplaceFolder only: commits to `other` (beside final_dir()) instead, e.g. a failed run's
  /// report kept for inspection without touching the good outputs.
  Status CommitAs(const std::filesystem::path& other);

 private:
  StagedOutputDir(std::filesystem::path final_dir, std::filesystem::path staging, Mode mode)
      : final_(std::move(final_dir)), staging_(std::move(staging)), mode_(mode) {}
  std::filesystem::path final_, staging_;
  Mode mode_;
  bool done_ = false;
};

/// fsyncs a directory, so that renames and new entries in it survive a power cut or a crash
/// (AtomicOutput::Commit() syncs the file, not its folder). IoError naming the directory.
Status SyncDirectory(const std::filesystem::path& dir);

/// Writes `contents` to `path` through an AtomicOutput.
Status WriteFileAtomic(const std::filesystem::path& path, const std::string& contents);

/// Calls `write(temp_path)`, which must return Status, then commits on success.
Status WriteAtomically(const std::filesystem::path& path,
                       const std::function<Status(const std::filesystem::path&)>& write);

}  // namespace m23
