// Reading and writing meshes: PLY (ASCII and binary of both endiannesses, per-vertex normals
// and colours, face lists with optional face normals, tristrips) and OBJ in; binary PLY with
// normals (and face normals when the mesh has them) out.
#pragma once

#include <filesystem>

#include "core/mesh.h"
#include "core/status.h"

namespace m23 {

/// Reads a .ply or .obj file and validates it (ValidateMesh). Polygons are triangulated.
/// Errors name the file and say what is wrong: missing, unknown format, truncated,
/// inconsistent counts, indices out of range, NaN coordinates, empty.
StatusOr<Mesh> ReadMesh(const std::filesystem::path& path);

/// Writes binary little-endian PLY with vertex normals (computed when the mesh has none), colours
/// and face normals when present, atomically (temporary file, fsync, rename).
Status WriteMeshPly(const std::filesystem::path& path, const Mesh& mesh);

}  // namespace m23
