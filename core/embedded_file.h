// Files built into a library as string constants (m23_embed_files in cmake/m23.cmake, which runs
// cmake/embed_files.cmake), so that a binary needs no files beside it: the service's status page,
// the report's 3D viewer. Each library declares its own list, `const std::vector<EmbeddedFile>& Name()`.
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace m23 {

struct EmbeddedFile {
  const char* name;       ///< File name in its source folder, e.g. "status.js".
  std::string_view text;  ///< Its content.
};

/// The file named `name` of `files`, or null.
inline const EmbeddedFile* FindEmbeddedFile(const std::vector<EmbeddedFile>& files, const std::string& name) {
  for (const EmbeddedFile& file : files) {
    if (name == file.name) return &file;
  }
  return nullptr;
}

}  // namespace m23
