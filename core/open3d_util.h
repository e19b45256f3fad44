// Conversions between our Mesh and Open3D's, for the few .cc files that use Open3D.
// Private to core: never include this from a public header.
#pragma once

#include <open3d/geometry/TriangleMesh.h>

#include "core/mesh.h"

namespace m23 {

/// Routes Open3D's own messages to errors only (ours say what failed, with the file name).
void InitOpen3dLogging();

open3d::geometry::TriangleMesh ToOpen3d(const Mesh& mesh);
Mesh FromOpen3d(const open3d::geometry::TriangleMesh& mesh);

}  // namespace m23
