#include "service/internal/paths.h"

#include <algorithm>

namespace m23 {
namespace fs = std::filesystem;
namespace {

constexpr const char* kManifestName = "session.json";

// A client's relative path: not empty, not absolute, no `..`. `what` names it in messages, `base`
// the folder it is relative to.
Status CheckRelative(const std::string& relative, const std::string& what, const std::string& base,
                     StatusCode escape_code) {
  if (relative.empty()) return InvalidInput(what + ": empty path");
  if (relative.find('\0') != std::string::npos) return InvalidInput(what + ": path holds a NUL byte");
  const fs::path path(relative);
  if (path.is_absolute())
    return {escape_code, what + " " + relative + " is absolute (give it relative to " + base + ")"};
  for (const fs::path& part : path) {
    if (part == "..") return {escape_code, what + " " + relative + " leaves " + base + " (..)"};
  }
  return Status::Ok();
}

}  // namespace

bool IsWithin(const fs::path& path, const fs::path& base) {
  const auto [base_end, path_it] = std::mismatch(base.begin(), base.end(), path.begin(), path.end());
  (void)path_it;
  return base_end == base.end();
}

StatusOr<fs::path> ResolveSessionDir(const fs::path& root, const std::string& relative) {
  M23_RETURN_IF_ERROR(CheckRelative(relative, "session", "the root", StatusCode::kInvalidInput));
  std::error_code ec;
  const fs::path candidate = root / fs::path(relative).lexically_normal();
  if (!fs::exists(candidate, ec)) return NotFound("no session folder " + relative + " under the root");
  const fs::path dir = fs::canonical(candidate, ec);
  if (ec) return NotFound("session " + relative + ": cannot resolve: " + ec.message());
  if (!IsWithin(dir, root)) return PermissionDenied("session " + relative + " leaves the root through a symlink");
  if (!fs::is_directory(dir, ec)) return InvalidInput("session " + relative + " is not a folder");
  if (!fs::is_regular_file(fs::symlink_status(dir / kManifestName, ec))) {
    return NotFound(relative + " is not a session (no session.json)");
  }
  return dir;
}

std::vector<std::string> ListSessions(const fs::path& root, int max_depth) {
  std::vector<std::string> sessions;
  std::error_code ec;
  fs::recursive_directory_iterator it(root, fs::directory_options::skip_permission_denied, ec);
  for (; !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
    const fs::directory_entry& entry = *it;
    if (entry.is_symlink(ec) || !entry.is_directory(ec)) continue;
    if (entry.path().filename().string().starts_with(".")) {
      it.disable_recursion_pending();
      continue;
    }
    if (fs::is_regular_file(fs::symlink_status(entry.path() / kManifestName, ec))) {
      sessions.push_back(entry.path().lexically_relative(root).generic_string());
      it.disable_recursion_pending();
    } else if (it.depth() + 1 >= max_depth) {
      it.disable_recursion_pending();
    }
  }
  std::sort(sessions.begin(), sessions.end());
  return sessions;
}

std::vector<Artifact> ListArtifacts(const fs::path& run_dir) {
  std::vector<Artifact> artifacts;
  std::error_code ec;
  fs::recursive_directory_iterator it(run_dir, fs::directory_options::skip_permission_denied, ec);
  for (; !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
    const fs::directory_entry& entry = *it;
    if (entry.is_symlink(ec) || !entry.is_regular_file(ec)) continue;
    artifacts.push_back({entry.path().lexically_relative(run_dir).generic_string(), entry.file_size(ec)});
  }
  std::sort(artifacts.begin(), artifacts.end(), [](const Artifact& a, const Artifact& b) { return a.path < b.path; });
  return artifacts;
}

StatusOr<fs::path> ResolveArtifact(const fs::path& run_dir, const std::string& relative) {
  M23_RETURN_IF_ERROR(CheckRelative(relative, "artifact", "the job's folder", StatusCode::kPermission));
  std::error_code ec;
  const fs::path base = fs::canonical(run_dir, ec);
  if (ec) return NotFound("no artifacts yet (no run folder)");
  const fs::path candidate = base / relative;
  if (!fs::exists(candidate, ec)) return NotFound("no artifact " + relative);
  const fs::path file = fs::canonical(candidate, ec);
  if (ec) return NotFound("artifact " + relative + ": cannot resolve: " + ec.message());
  if (!IsWithin(file, base))
    return PermissionDenied("artifact " + relative + " leaves the job's folder through a symlink");
  if (!fs::is_regular_file(file, ec)) return NotFound("artifact " + relative + " is not a file");
  return file;
}

}  // namespace m23
