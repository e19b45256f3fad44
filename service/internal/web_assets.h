// The status page's files (service/web/), embedded in the library at build time
// (cmake/embed_files.cmake), so that `merge23d serve` needs no files beside its binary.
#pragma once

#include <string_view>
#include <vector>

namespace m23 {

struct EmbeddedFile {
  const char* name;       ///< File name in service/web/, e.g. "status.js".
  std::string_view text;  ///< Its content.
};

/// status.html, status.js, status.css.
const std::vector<EmbeddedFile>& WebAssets();

}  // namespace m23
