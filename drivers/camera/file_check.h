// Checks of downloaded image files, shared by the gphoto2 camera and the fake (and their tests).
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>

#include "core/status.h"

namespace m23 {

/// Checks a downloaded file: `expected_size` bytes when not negative, and for formats we know by
/// their name (JPEG, TIFF-based RAW such as DNG/CR2/NEF/ARW, PNG) the signature at its start
/// (and a JPEG's end marker). DeviceError(GP_ERROR_CORRUPTED_DATA = -102) naming `name` otherwise.
Status CheckDownloadedFile(const std::filesystem::path& path, const std::string& name, int64_t expected_size);

/// Device code of a corrupted download (libgphoto2's GP_ERROR_CORRUPTED_DATA).
inline constexpr int kCorruptedDataCode = -102;

}  // namespace m23
