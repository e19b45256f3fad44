// Geometry enhancement: moves the mesh's vertices so that the surface carries the blended
// normals' detail (Merge2-3D, Berkiten et al., section 3.3), by nonlinear least squares (Ceres).
//
// Energy over the vertex positions x (docs/algorithms.md), with l the mean edge length:
//   position_weight sum_i a_i |x_i - x_i^0|^2 / l^2
//   + normal_weight sum_f A_f |n_f(x) - N_f|^2        (normal_term = face)
//   or normal_weight sum_f A_f sum_(a,b in f) ((N_a + N_b)/|N_a + N_b| . (x_b - x_a))^2 / l^2  (edge)
//   + vertex_weight sum_i a_i |n_i(x) - N_i|^2  (n_i the angle-weighted vertex normal)
// where a_i and A_f are vertex and face areas over their means, n_f(x) the unit normal of face f
// and N_f the normalised mean of the blended normals at its corners. The face term is nonlinear,
// so it keeps working when the surface tilts far from the input; the position term keeps the
// low frequencies of the input (the coarse scan is metrically right, the maps are not).
#pragma once

#include <vector>

#include "core/json.h"
#include "core/mesh.h"
#include "core/status.h"

namespace m23 {

struct EnhancementOptions {
  double position_weight = 0.02;     ///< Weight of the position term (> 0).
  double normal_weight = 1.0;        ///< Weight of the normal term (> 0).
  std::string normal_term = "face";  ///< `face` (unit face normals match) or `edge` (edges orthogonal).
  /// Weight of the vertex-normal term (>= 0; 0 leaves it out): each vertex's angle-weighted
  /// normal matches its target, as the maps show interpolated vertex normals.
  double vertex_weight = 0.0;
  int max_iterations = 30;  ///< Levenberg-Marquardt iterations (>= 1).
  /// `cgnr` (Jacobi-preconditioned conjugate gradients on the normal equations) or `cholesky`
  /// (sparse normal Cholesky on SuiteSparse). On the armadillo cgnr ends within 0.05 degree of
  /// cholesky's minimum in half its time with the face term, a sixth with the vertex term.
  std::string linear_solver = "cgnr";
  int threads = 0;  ///< Solver threads; 0: all cores.

  Status Check() const;
};

struct EnhancementResult {
  Mesh mesh;  ///< The enhanced mesh (normals recomputed).
  double initial_cost = 0;
  double final_cost = 0;
  int iterations = 0;
  double seconds = 0;
  bool usable = false;  ///< Ceres says the solution is usable and the cost went down.
  std::string report;   ///< Ceres's brief report.
  Json ToJson() const;
};

/// `target_normals` has one unit normal per vertex of `mesh` (e.g. BlendNormals' output).
StatusOr<EnhancementResult> EnhanceGeometry(const Mesh& mesh, const std::vector<Eigen::Vector3d>& target_normals,
                                            const EnhancementOptions& options);

}  // namespace m23
