// The report's own script (pipeline/web/viewer.js), embedded in the library at build time.
#pragma once

#include <vector>

#include "core/embedded_file.h"

namespace m23 {

/// viewer.js.
const std::vector<EmbeddedFile>& ReportAssets();

}  // namespace m23
