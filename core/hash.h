// SHA-256, the one checksum of the project: frames in the manifest, step stamps, artifacts.
#pragma once

#include <filesystem>
#include <string>

#include "core/status.h"

namespace m23 {

/// Hex SHA-256 of a file, read in chunks. IoError naming the file when it cannot be read.
StatusOr<std::string> Sha256OfFile(const std::filesystem::path& path);

/// Hex SHA-256 of bytes in memory.
std::string Sha256OfBytes(const std::string& bytes);

}  // namespace m23
