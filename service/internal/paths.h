// Which files the processing service may touch: session folders under ROOT, artifacts under a
// job's run folder. Every path from a client goes through one of these functions.
//
// The rules: a client's path is relative, has no `..` component, and once every symlink is
// resolved (std::filesystem::canonical) it still lies inside its base folder. Errors are
// InvalidInput (malformed: absolute, `..`), PermissionDenied (a symlink leads out), NotFound
// (no such folder or file, not a session).
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "core/status.h"

namespace m23 {

/// Whether `path` is `base` or lies below it, component by component (both canonical).
bool IsWithin(const std::filesystem::path& path, const std::filesystem::path& base);

/// The canonical folder of session `relative` under `root` (itself canonical): a folder holding a
/// regular file session.json.
StatusOr<std::filesystem::path> ResolveSessionDir(const std::filesystem::path& root, const std::string& relative);

/// Session folders under `root` (canonical), relative to it and sorted: folders holding a
/// session.json, searched to a depth of `max_depth`, without following symlinks or entering
/// hidden folders (the service's own state lives in `.merge23d-serve*`) or sessions.
std::vector<std::string> ListSessions(const std::filesystem::path& root, int max_depth = 4);

/// A file of a job's run folder.
struct Artifact {
  std::string path;     ///< Relative to the run folder, '/'-separated.
  uint64_t size_bytes;  ///< Its size.
};

/// The regular files under `run_dir` (symlinks are neither followed nor listed), sorted by path.
/// Empty when the folder does not exist.
std::vector<Artifact> ListArtifacts(const std::filesystem::path& run_dir);

/// The canonical path of artifact `relative` of `run_dir`: a regular file inside it.
StatusOr<std::filesystem::path> ResolveArtifact(const std::filesystem::path& run_dir, const std::string& relative);

}  // namespace m23
