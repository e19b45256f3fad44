// The status page's files (service/web/), embedded in the library at build time.
#pragma once

#include <vector>

#include "core/embedded_file.h"

namespace m23 {

/// status.html, status.js, status.css.
const std::vector<EmbeddedFile>& WebAssets();

}  // namespace m23
