#include "core/file_util.h"

#include <fcntl.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <vector>

namespace m23 {
namespace fs = std::filesystem;

Status CheckExists(const fs::path& path) {
  std::error_code ec;
  if (fs::exists(path, ec)) return Status::Ok();
  if (!ec || ec == std::errc::no_such_file_or_directory) return NotFound(path.string() + ": no such file");
  return IoError(path.string() + ": cannot be looked at: " + ec.message());
}

StatusOr<std::string> ReadTextFile(const fs::path& path) {
  std::error_code ec;
  M23_RETURN_IF_ERROR(CheckExists(path));
  if (fs::is_directory(path, ec)) return InvalidInput(path.string() + ": is a directory, expected a file");
  std::ifstream in(path, std::ios::binary);
  if (!in) return IoError(path.string() + ": cannot open for reading: " + std::strerror(errno));
  std::ostringstream buffer;
  buffer << in.rdbuf();
  if (in.bad()) return IoError(path.string() + ": read failed");
  return buffer.str();
}

size_t FindControlCharacter(std::string_view text, std::string_view allowed) {
  for (size_t i = 0; i < text.size(); ++i) {
    const auto c = static_cast<unsigned char>(text[i]);
    if (c < 0x20 && allowed.find(text[i]) == std::string_view::npos) return i;
  }
  return std::string_view::npos;
}

fs::path SharedDataDir() {
  const char* env = std::getenv("M23_SHARED_DATA_DIR");
  return env ? fs::path(env) : fs::path("../shared/data");
}

StatusOr<uint64_t> FreeBytes(const fs::path& path) {
  struct statvfs vfs {};
  if (::statvfs(path.c_str(), &vfs) != 0) {
    return IoError(path.string() + ": cannot read the free space: " + std::strerror(errno));
  }
  return static_cast<uint64_t>(vfs.f_bavail) * vfs.f_frsize;
}

Status EnsureDirectory(const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return IoError(dir.string() + ": cannot create directory: " + ec.message());
  return Status::Ok();
}

namespace {

bool IsUnder(const fs::path& inner, const fs::path& outer) {
  auto o = outer.begin(), i = inner.begin();
  for (; o != outer.end(); ++o, ++i) {
    if (o->empty()) continue;  // a trailing separator
    if (i == inner.end() || *i != *o) return false;
  }
  return true;
}

}  // namespace

Status CheckConfinedTo(const fs::path& root, const fs::path& path) {
  std::error_code ec;
  const fs::path real_root = fs::weakly_canonical(fs::absolute(root, ec), ec);
  if (ec) return IoError(root.string() + ": cannot resolve: " + ec.message());
  const fs::path real = fs::weakly_canonical(fs::absolute(path, ec), ec);
  if (ec) return IoError(path.string() + ": cannot resolve: " + ec.message());
  if (!IsUnder(real, real_root)) {
    return InvalidInput(path.string() + ": leads to " + real.string() + ", outside " + root.string() +
                        " (through a symbolic link); refusing to write or delete there");
  }
  if (!fs::is_directory(fs::symlink_status(real, ec))) return Status::Ok();
  for (auto it = fs::recursive_directory_iterator(real, fs::directory_options::none, ec);
       !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
    if (!it->is_symlink(ec)) continue;
    const fs::path target = fs::weakly_canonical(it->path(), ec);
    if (ec || !IsUnder(target, real_root)) {
      return InvalidInput(it->path().string() + ": a symbolic link to " + (ec ? std::string("?") : target.string()) +
                          ", outside " + root.string() + "; refusing to write or delete there");
    }
  }
  if (ec) return IoError(path.string() + ": cannot list: " + ec.message());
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

StatusOr<StagedOutputDir> StagedOutputDir::Make(const fs::path& final_dir, Mode mode) {
  const std::string tag = ".merge23d-staging-" + std::to_string(getpid()) + "-";
  fs::path staging;
  if (mode == Mode::kReplaceFolder) {
    const fs::path parent = final_dir.parent_path().empty() ? fs::path(".") : final_dir.parent_path();
    M23_RETURN_IF_ERROR(EnsureDirectory(parent));
    staging = parent / (tag + final_dir.filename().string());
  } else {
    M23_RETURN_IF_ERROR(EnsureDirectory(final_dir));
    staging = final_dir / tag;
  }
  std::error_code ec;
  fs::remove_all(staging, ec);  // a run of an earlier process with this pid
  M23_RETURN_IF_ERROR(EnsureDirectory(staging));
  return StagedOutputDir(final_dir, staging, mode);
}

StagedOutputDir::StagedOutputDir(StagedOutputDir&& other) noexcept
    : final_(std::move(other.final_)), staging_(std::move(other.staging_)), mode_(other.mode_), done_(other.done_) {
  other.done_ = true;
}

StagedOutputDir::~StagedOutputDir() {
  if (done_) return;
  std::error_code ec;
  fs::remove_all(staging_, ec);
}

Status StagedOutputDir::CommitAs(const fs::path& other) {
  if (mode_ != Mode::kReplaceFolder) return Failed("StagedOutputDir::CommitAs: only for kReplaceFolder");
  final_ = other;
  return Commit();
}

Status StagedOutputDir::Commit() {
  if (done_) return Failed("StagedOutputDir::Commit: already committed");
  std::error_code ec;
  // Moves `from` onto `to`: a folder in the way is renamed aside first and removed after.
  auto replace = [&](const fs::path& from, const fs::path& to, const fs::path& aside) -> Status {
    const fs::file_status existing = fs::symlink_status(to, ec);
    const bool folder_in_way = fs::is_directory(existing);
    if (folder_in_way) {
      fs::rename(to, aside, ec);
      if (ec) return IoError(to.string() + ": cannot move the previous outputs aside: " + ec.message());
    }
    fs::rename(from, to, ec);
    if (ec) {
      std::error_code ignored;
      if (folder_in_way) fs::rename(aside, to, ignored);  // put the previous outputs back
      return IoError(to.string() + ": cannot move the new outputs into place: " + ec.message());
    }
    if (folder_in_way) fs::remove_all(aside, ec);
    return Status::Ok();
  };
  const std::string old = ".merge23d-previous-" + std::to_string(getpid()) + "-";
  if (mode_ == Mode::kReplaceFolder) {
    const fs::path parent = staging_.parent_path();
    M23_RETURN_IF_ERROR(replace(staging_, final_, parent / (old + final_.filename().string())));
    done_ = true;
    return SyncDirectory(parent);
  }
  // All or nothing: every namesake is moved aside first, then every new entry moved in; a rename
  // that fails in either phase undoes the ones before it, so the folder holds either the previous
  // outputs or the new ones, never a mix. (A crash between the renames leaves the previous
  // entries under .merge23d-previous-<pid>-<name>, beside whatever was moved in already.)
  std::vector<fs::path> entries;
  for (const auto& entry : fs::directory_iterator(staging_, ec)) entries.push_back(entry.path());
  if (ec) return IoError(staging_.string() + ": cannot list: " + ec.message());
  std::sort(entries.begin(), entries.end());
  std::vector<std::pair<fs::path, fs::path>> moved_aside;  // (final entry, where it went)
  auto restore_aside = [&] {
    std::error_code ignored;
    for (auto it = moved_aside.rbegin(); it != moved_aside.rend(); ++it) fs::rename(it->second, it->first, ignored);
  };
  for (const fs::path& entry : entries) {  // a link in the way is refused before anything moves
    const fs::path target = final_ / entry.filename();
    if (fs::is_symlink(fs::symlink_status(target, ec))) {
      return IoError(target.string() +
                     ": is a symbolic link; outputs never replace or write through one (nothing "
                     "was replaced)");
    }
  }
  for (const fs::path& entry : entries) {
    const fs::path target = final_ / entry.filename();
    if (!fs::exists(fs::symlink_status(target, ec))) continue;
    const fs::path aside = final_ / (old + entry.filename().string());
    fs::rename(target, aside, ec);
    if (ec) {
      const std::string why = ec.message();
      restore_aside();
      return IoError(target.string() + ": cannot move the previous output aside (nothing was replaced): " + why);
    }
    moved_aside.emplace_back(target, aside);
  }
  std::vector<fs::path> moved_in;
  for (const fs::path& entry : entries) {
    const fs::path target = final_ / entry.filename();
    fs::rename(entry, target, ec);
    if (ec) {
      const std::string why = ec.message();
      std::error_code ignored;
      for (const fs::path& placed : moved_in) fs::rename(placed, staging_ / placed.filename(), ignored);
      restore_aside();
      return IoError(target.string() +
                     ": cannot move the new output into place (the previous outputs were put back): " + why);
    }
    moved_in.push_back(target);
  }
  done_ = true;
  for (const auto& [target, aside] : moved_aside) fs::remove_all(aside, ec);
  fs::remove_all(staging_, ec);
  return SyncDirectory(final_);
}

}  // namespace m23
