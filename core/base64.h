// Base64 (RFC 4648, with padding): binary data inside text files, such as the meshes a report's
// 3D viewer reads from a script.
#pragma once

#include <string>
#include <string_view>

#include "core/status.h"

namespace m23 {

/// `bytes` in base64.
std::string Base64(std::string_view bytes);
/// The bytes of base64 `text` (padding required, no white space); InvalidInput naming the first
/// character that is not base64.
StatusOr<std::string> FromBase64(std::string_view text);

}  // namespace m23
