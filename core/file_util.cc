#include "core/file_util.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>

namespace m23 {
namespace fs = std::filesystem;

StatusOr<std::string> ReadTextFile(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) return NotFound(path.string() + ": no such file");
  if (fs::is_directory(path, ec)) return InvalidInput(path.string() + ": is a directory, expected a file");
  std::ifstream in(path, std::ios::binary);
  if (!in) return IoError(path.string() + ": cannot open for reading: " + std::strerror(errno));
  std::ostringstream buffer;
  buffer << in.rdbuf();
  if (in.bad()) return IoError(path.string() + ": read failed");
  return buffer.str();
}

fs::path SharedDataDir() {
  const char* env = std::getenv("M23_SHARED_DATA_DIR");
  return env ? fs::path(env) : fs::path("../shared/data");
}

Status EnsureDirectory(const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return IoError(dir.string() + ": cannot create directory: " + ec.message());
  return Status::Ok();
}

namespace {

fs::path MakeTempPath(const fs::path& final_path) {
  static std::atomic<int> counter{0};
  // Keep the extension last: writers such as OpenCV's and Open3D's choose the format by it.
  const std::string stem = final_path.stem().string();
  const std::string name = "." + stem + ".part-" + std::to_string(::getpid()) + "-" + std::to_string(counter++) +
                           final_path.extension().string();
  return final_path.parent_path() / name;
}

}  // namespace

AtomicOutput::AtomicOutput(fs::path final_path)
    : final_path_(std::move(final_path)), temp_path_(MakeTempPath(final_path_)) {}

AtomicOutput::~AtomicOutput() {
  if (!committed_) {
    std::error_code ec;
    fs::remove(temp_path_, ec);
  }
}

Status AtomicOutput::Commit() {
  const int fd = ::open(temp_path_.c_str(), O_RDONLY);
  if (fd < 0) return IoError(final_path_.string() + ": the temporary file was not written");
  const int sync_result = ::fsync(fd);
  ::close(fd);
  if (sync_result != 0) return IoError(final_path_.string() + ": fsync failed: " + std::strerror(errno));
  std::error_code ec;
  fs::rename(temp_path_, final_path_, ec);
  if (ec) return IoError(final_path_.string() + ": cannot rename into place: " + ec.message());
  committed_ = true;
  return Status::Ok();
}

Status SyncDirectory(const fs::path& dir) {
  const int fd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return IoError(dir.string() + ": cannot open directory to sync: " + std::strerror(errno));
  const int sync_result = ::fsync(fd);
  const int sync_errno = errno;
  ::close(fd);
  if (sync_result != 0) return IoError(dir.string() + ": fsync of the directory failed: " + std::strerror(sync_errno));
  return Status::Ok();
}

Status WriteAtomically(const fs::path& path, const std::function<Status(const fs::path&)>& write) {
  if (!path.parent_path().empty()) M23_RETURN_IF_ERROR(EnsureDirectory(path.parent_path()));
  AtomicOutput output(path);
  M23_RETURN_IF_ERROR(write(output.temp_path()));
  return output.Commit();
}

Status WriteFileAtomic(const fs::path& path, const std::string& contents) {
  return WriteAtomically(path, [&](const fs::path& temp) -> Status {
    std::ofstream out(temp, std::ios::binary | std::ios::trunc);
    if (!out) return IoError(path.string() + ": cannot open for writing: " + std::strerror(errno));
    out.write(contents.data(), static_cast<std::streamsize>(contents.size()));
    out.close();
    if (!out) return IoError(path.string() + ": write failed (disk full?)");
    return Status::Ok();
  });
}

}  // namespace m23
