// Iterated Nehab et al. 2005 ("Efficiently combining positions and normals for precise 3D
// geometry", SIGGRAPH 2005) on triangle meshes: the baseline the Merge2-3D paper compares its
// geometry step with. Implemented from the paper (docs/baselines.md).
//
// Each iteration:
//  1. Normal correction (Nehab et al., section 3): the measured normals keep their high
//     frequencies, the positions supply the low ones. Both the target normals N and the mesh's own
//     normals m are low-passed by the same filter S (a diffusion over the mesh of width
//     `correction_sigma_edges` mean edge lengths); each target is rotated by the rotation that
//     takes S(N)_i onto S(m)_i.
//  2. One linear least-squares solve (section 4, the mesh form) over one scalar t_i per vertex,
//     x_i = p_i + t_i N'_i (each vertex moves along its corrected target normal):
//       sum_i (w_p,i (x_i - a_i) . N'_i)^2
//       + sum_i sum_(faces f around i, opposite edge (j, k)) (w_n,i N'_i . (x_k - x_j))^2,
//     w_p,i = lambda c_i, w_n,i = (1 - lambda)(1 - c_i) / sqrt(valence_i) (the `unsquared`
//     convention of the original code, whose rows carry lambda and 1 - lambda; `squared` uses
//     sqrt of both, so that lambda multiplies the energy), c_i the position confidence and a_i
//     the anchor (the iteration's input positions, or the original ones). The normal equations
//     are factorised by CHOLMOD.
//  3. Re-linearise at the new positions and repeat.
#pragma once

#include <string>
#include <vector>

#include "core/json.h"
#include "core/mesh.h"
#include "core/status.h"

namespace m23 {

struct NehabOptions {
  /// Trade-off between positions and normals, in (0, 1). 0.1 is the original code's default,
  /// which weights rows by lambda and 1 - lambda (see `weighting`).
  double lambda = 0.1;
  /// `unsquared`: rows weighted by lambda and 1 - lambda (the original code; 0.1 there is about
  /// 0.01 in the squared form); `squared`: by sqrt(lambda) and sqrt(1 - lambda), so the energy is
  /// lambda E_p + (1 - lambda) E_n.
  std::string weighting = "unsquared";
  /// Re-linearisations (>= 1); each is one normal correction and one sparse Cholesky solve.
  int iterations = 3;
  /// Width of the normal-correction low-pass filter, mean edge lengths (>= 0; 0: no correction).
  double correction_sigma_edges = 4.0;
  /// `original`: every iteration's position term pulls toward the first input (re-linearising
  /// one energy); `input`: toward that iteration's input (Nehab run again on its own output,
  /// which lowers the effective lambda at each pass: measured worse, docs/baselines.md).
  std::string anchor = "original";

  Status Check() const;
};

struct NehabResult {
  Mesh mesh;  ///< Same connectivity as the input; normals recomputed.
  int iterations = 0;
  std::vector<double> rms_step;  ///< RMS of t per iteration, in the mesh's units.
  double seconds = 0;
  Json ToJson() const;
};

/// `target_normals`: one unit normal per vertex. `position_confidence`: empty (0.5 everywhere:
/// lambda alone sets the balance) or one value in (0, 1) per vertex.
StatusOr<NehabResult> IteratedNehab(const Mesh& mesh, const std::vector<Eigen::Vector3d>& target_normals,
                                    const std::vector<double>& position_confidence, const NehabOptions& options);

/// Low-pass of a per-vertex vector field by `steps` Jacobi steps of umbrella diffusion
/// (f_i <- (f_i + sum_j f_j) / (1 + valence_i)); a step spreads by about 0.43 squared edge
/// lengths of variance per axis on a regular mesh, so sigma = s edges needs s^2 / 0.43 steps.
std::vector<Eigen::Vector3d> DiffuseVertexField(const std::vector<std::vector<int>>& neighbors,
                                                std::vector<Eigen::Vector3d> field, int steps);

/// Steps of DiffuseVertexField for a Gaussian of `sigma_edges` mean edge lengths.
int DiffusionStepsForSigma(double sigma_edges);

}  // namespace m23
