// Files: reading whole files, and writing them so that a partial file never looks complete.
#pragma once

#include <filesystem>
#include <functional>
#include <string>

#include "core/status.h"

namespace m23 {

/// Reads a whole file. NotFound when it does not exist; IoError when it cannot be read.
StatusOr<std::string> ReadTextFile(const std::filesystem::path& path);

/// Where the shared real data is: $M23_SHARED_DATA_DIR, else ../shared/data (beside a checkout,
/// relative to the working directory). The folder may be absent; callers check.
std::filesystem::path SharedDataDir();

/// Creates `dir` and its parents when missing; IoError naming the directory otherwise.
Status EnsureDirectory(const std::filesystem::path& dir);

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

/// fsyncs a directory, so that renames and new entries in it survive a power cut or a crash
/// (AtomicOutput::Commit() syncs the file, not its folder). IoError naming the directory.
Status SyncDirectory(const std::filesystem::path& dir);

/// Writes `contents` to `path` through an AtomicOutput.
Status WriteFileAtomic(const std::filesystem::path& path, const std::string& contents);

/// Calls `write(temp_path)`, which must return Status, then commits on success.
Status WriteAtomically(const std::filesystem::path& path,
                       const std::function<Status(const std::filesystem::path&)>& write);

}  // namespace m23
