// File-name helpers (header-only: the virtual camlib, which links nothing of ours, uses them too).
#pragma once

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <set>
#include <string>

namespace m23 {

/// The extension of `path` in lower case, with its dot (".cr2"), or "".
inline std::string LowerExtension(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext;
}

/// Whether a file name has the extension of a camera RAW format LibRaw decodes.
inline bool HasRawExtension(const std::filesystem::path& path) {
  static const std::set<std::string> kRaw = {".dng", ".cr2", ".cr3", ".crw", ".nef", ".nrw", ".arw", ".srf",
                                             ".sr2", ".raf", ".orf", ".rw2", ".pef", ".srw", ".3fr", ".iiq"};
  return kRaw.count(LowerExtension(path)) > 0;
}

}  // namespace m23
