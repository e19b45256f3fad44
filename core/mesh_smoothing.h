// Gaussian smoothing of a mesh's geometry, as Rusinkiewicz's trimesh2 `smooth_mesh` does it;
// used to make the coarse input from the truth (the Merge2-3D paper's protocol: sigma = 4 x the
// mean edge length).
#pragma once

#include "core/mesh.h"
#include "core/status.h"

namespace m23 {

struct MeshSmoothingOptions {
  /// Width of the Gaussian, in the mesh's units (> 0). The paper uses 4 x MeanEdgeLength().
  double sigma = 0;
  /// true: trimesh2's corrected filter, v + d - G(d) (a second-Laplacian step, so the mesh loses
  /// its detail without shrinking); false: the plain Gaussian average v + d.
  bool second_laplacian = true;

  Status Check() const;
};

/// Smooths the vertices in place (faces unchanged, normals recomputed when present).
///
/// For each vertex v, d(v) is the displacement toward the Gaussian-weighted average of the
/// vertices reachable from v through edges within 2.5 sigma, each weighted by its area (a third
/// of its faces' areas) and by n_v . n_u with normals first diffused at sigma / 2 (vertices facing
/// away, n_v . n_u <= 0, are not crossed), plus trimesh2's one-ring correction for small
/// neighbourhoods. G(d) filters the displacement field d the same way.
Status SmoothMesh(const MeshSmoothingOptions& options, Mesh* mesh);

}  // namespace m23
