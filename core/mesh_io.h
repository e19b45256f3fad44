// Reading and writing meshes: PLY (ASCII and binary of both endiannesses, per-vertex normals
// and colours, face lists and tristrips) and OBJ in; binary PLY with normals out.
#pragma once

#include <filesystem>

#include "core/mesh.h"
#include "core/status.h"

namespace m23 {

/// Reads a .ply or .obj file and validates it (ValidateMesh). Polygons are triangulated.
/// Errors name the file and say what is wrong: missing, unknown format, truncated,
/// inconsistent counts, indices out of range, NaN coordinates, empty.
StatusOr<Mesh> ReadMesh(const std::filesystem::path& path);

/// Writes binary little-endian PLY with normals (and colours when present), atomically.
Status WriteMeshPly(const std::filesystem::path& path, const Mesh& mesh);

}  // namespace m23
