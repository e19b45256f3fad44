// Geometric and normal error of a mesh against a ground truth, in the paper's units: distances
// as fractions of the truth's bounding-sphere radius, normal errors in degrees.
#pragma once

#include <cstdint>
#include <filesystem>
#include <vector>

#include "core/json.h"
#include "core/mesh.h"
#include "core/status.h"

namespace m23 {

struct EvaluationOptions {
  /// Points sampled uniformly by area on each surface (>= 1000).
  int samples = 200000;
  /// Seed of the sampling.
  uint64_t seed = 7;

  Status Check() const;
};

/// Distances are pooled over both directions: samples of the mesh to the truth and samples of
/// the truth to the mesh (so missing parts and extra parts both count). Normal errors compare
/// the face normal at each sample with the face normal at its closest point on the other
/// surface (geometry only: stored vertex normals are ignored).
struct EvaluationResult {
  double radius = 0;  ///< Bounding-sphere radius of the truth.
  int samples = 0;    ///< Per surface.
  double rms_over_radius = 0;
  double mean_over_radius = 0;
  double p95_over_radius = 0;
  double hausdorff_over_radius = 0;  ///< Largest distance in either direction.
  double normal_mean_deg = 0;
  double normal_median_deg = 0;

  /// The keys above (without `samples` and `radius` renamed), for `--json`.
  Json ToJson() const;
};

StatusOr<EvaluationResult> EvaluateMesh(const Mesh& mesh, const Mesh& truth, const EvaluationOptions& options);

/// Distance of each vertex of `mesh` to the surface of `truth`.
StatusOr<std::vector<double>> VertexDistances(const Mesh& mesh, const Mesh& truth);

/// Which of the truth's vertices the normal maps saw: each is labelled by the closest face of
/// `reference` (the mesh the maps were blended on), seen when that face received a sample of some
/// map (`views_per_face` > 0, BlendResult's). Depends on neither result: label once, split many.
StatusOr<std::vector<bool>> SeenTruthVertices(const Mesh& truth, const Mesh& reference,
                                              const std::vector<int>& views_per_face);

/// Where a result's error is: in what the maps saw, or beside it. For the truth's vertices
/// labelled seen (SeenTruthVertices) and the others, the rms distance to the surface of `mesh`, in
/// units of the truth's bounding-sphere radius.
struct SeenSplit {
  double seen_rms_over_radius = 0;
  double unseen_rms_over_radius = 0;   ///< 0 when every vertex was seen.
  double unseen_vertex_fraction = 0;   ///< Of the truth's vertices.
  double unseen_share_of_squares = 0;  ///< The unseen vertices' part of the squared distances' sum.
  Json ToJson() const;
};
StatusOr<SeenSplit> SplitErrorBySeen(const Mesh& mesh, const Mesh& truth, const std::vector<bool>& seen);

/// Writes a PNG render of `mesh` coloured by `vertex_errors` (blue at 0 to red at
/// `saturation` or more), shaded by a headlight, seen from the world +z axis (y up). The paper's
/// Figure 3 saturates at 0.001 of the radius.
Status WriteErrorHeatmap(const std::filesystem::path& path, const Mesh& mesh, const std::vector<double>& vertex_errors,
                         double saturation, int width = 800, int height = 800);

}  // namespace m23
