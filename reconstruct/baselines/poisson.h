// Iterated screened Poisson surface reconstruction (Kazhdan et al. 2006, Kazhdan and Hoppe 2013)
// as a geometry-enhancement baseline, through Open3D's port (CreateFromPointCloudPoisson).
//
// Each pass (docs/baselines.md):
//  1. oriented points: the current surface's vertices with the target normals (plus, optionally,
//     samples of the surface with interpolated targets);
//  2. screened Poisson at the octree depth whose cell (the bounding cube, scaled by `scale`,
//     over 2^depth) is closest to the mean edge length of the current surface;
//  3. trimming of what lies outside the data only: output vertices farther than `trim_edges`
//     mean edge lengths from every input point are dropped with their faces (no density
//     quantile: that cuts real but sparsely sampled surface); then degenerate faces and unused
//     vertices go (Open3D 0.16 aborts on zero-area triangles in its query structures);
//  4. the target normals are carried onto the new vertices: the closest point of the previous
//     surface, its face's targets interpolated by barycentric weights and renormalised.
#pragma once

#include <vector>

#include "core/json.h"
#include "core/mesh.h"
#include "core/status.h"

namespace m23 {

struct PoissonOptions {
  /// Passes of reconstruction (>= 1).
  int iterations = 4;
  /// Octree depth; 0 picks the depth whose cell matches the mean edge length (else in [4, 12]).
  int depth = 0;
  /// Output vertices farther than this many mean edge lengths (of the input) from every input
  /// point are trimmed (> 0).
  double trim_edges = 2.0;
  /// Ratio of the reconstruction cube to the points' bounding cube (Open3D's `scale`, >= 1).
  double scale = 1.1;
  /// Extra oriented points per vertex, sampled uniformly by area on the current surface with the
  /// targets interpolated (>= 0; 0: the vertices alone).
  double samples_per_vertex = 0.0;
  /// Threads of Open3D's Poisson (>= 1); pinned to 1 by default (see docs/baselines.md).
  int threads = 1;

  Status Check() const;
};

struct PoissonResult {
  Mesh mesh;                                    ///< The last pass's surface (normals recomputed).
  std::vector<Eigen::Vector3d> target_normals;  ///< The targets carried onto its vertices.
  std::vector<int> depths;                      ///< Octree depth per pass.
  std::vector<int> trimmed_vertices;            ///< Per pass.
  int boundary_edges = 0;                       ///< Of the final mesh.
  double seconds = 0;
  Json ToJson() const;
};

/// `target_normals`: one unit normal per vertex of `mesh`.
StatusOr<PoissonResult> IteratedPoisson(const Mesh& mesh, const std::vector<Eigen::Vector3d>& target_normals,
                                        const PoissonOptions& options);

/// Carries per-vertex unit normals of `from` onto the vertices of `to` (closest point on `from`,
/// barycentric interpolation, renormalised).
StatusOr<std::vector<Eigen::Vector3d>> TransferVertexNormals(const Mesh& from,
                                                             const std::vector<Eigen::Vector3d>& from_normals,
                                                             const Mesh& to);

}  // namespace m23
