// Geometry enhancement: moves the mesh's vertices so that the surface carries the blended
// normals' detail (Merge2-3D, Berkiten et al., section 3.3), by a sequence of linear least-squares
// solves (Ceres, sparse Cholesky on SuiteSparse).
//
// Step k minimises over the vertex positions x (docs/algorithms.md), with l the mean edge
// length, A_f and a_i face and vertex areas over the mean face area, x0 the coarse mesh and xk
// the previous step's positions with their vertex normals n_i:
//   sum_f w_f A_f sum_(edges (a, b) of f) (N_f . (x_b - x_a))^2 / l^2            normal term
//   + w_p,k sum_i 2 a_i |x_i - x0_i|^2 / l^2                                        position term
//   + w_t sum_i 2 a_i |(I - n_i n_i^T)(x_i - xk_i)|^2 / l^2                         tangential term
//   + w_o sum_f w_f A_f |(x_b - x_a) x (x_c - x_a) / (2 Ak_f) - N_f|^2                orientation term
// Ak_f is face f's area at the previous step (the orientation term is bilinear in x, and each
// step takes one Gauss-Newton step of it). N_f is the target normal of face f (the maps' normal
// integrated over the pixels the face covers, BlendNormals), w_f its confidence. Then the low
// band of the displacement along the coarse mesh's vertex normals n0 is replaced by the coarse
// mesh's:
//   x_i <- x_i - (S s)_i n0_i,   s_i = n0_i . (x_i - x0_i),   S = (I + t L)^-1
// with L the graph Laplacian, t set by `anchor_wavelength_frac` (`anchor_field = vector` filters
// the 3D displacement instead: x <- x0 + (I - S)(x - x0)). The position weight halves at each
// step, from `position_weight_start` down to `position_weight`.
//
// Why each term: the normal term is linear (one factorisation per step) and exact for the
// integrated normal of a flat face (the mean normal over a surface patch is its vector area, the
// normal of the triangle through the patch's corners). The maps say where the surface bends, not
// where along the surface a vertex sits, so the tangential term keeps vertices from sliding:
// without it the mesh drifts sideways and its faces straddle the maps' creases (docs/algorithms.md
// measures each term). The coarse scan is metrically right at large scales and the maps are
// not (integrating their small biases drifts the surface), hence the position term and the
// low-band projection. The projection acts on the offset along the normals because that is what
// the maps cannot fix: a limb's thickness (its whole cross-section moved in or out) changes no
// normal, and the normal term, which rewards shorter edges where targets disagree, shrinks it. As
// a 3D field that offset turns around the limb and so passes a 3D filter as short-wavelength; as
// a scalar along the normals it is constant there, the lowest band. The normal term cannot tell a
// face from its mirror image, so a face folded over where no map sees it stayed folded; the
// orientation term unfolds it and resists faces' shrinking.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "core/config.h"
#include "core/json.h"
#include "core/mesh.h"
#include "core/options.h"
#include "core/status.h"
#include "reconstruct/sparse_cholesky.h"

namespace m23 {

struct EnhancementOptions {
  /// Steps of EnhanceGeometry with fixed targets (>= 1). The merge pipeline instead runs one
  /// step per refinement, re-blending the maps on each step's mesh.
  int iterations = 5;
  /// Position weight of the first step (> 0); it halves at every step...
  double position_weight_start = 0.01;
  /// ... down to this floor (> 0, at most position_weight_start).
  double position_weight = 0.000625;
  /// Weight of the tangential term (>= 0; 0 lets vertices slide freely, as fixed per-face targets
  /// tied to the faces, e.g. a truth's exact face normals, want).
  double tangential_weight = 0.1;
  /// Weight of the orientation term (>= 0; 0: none): each face's vector area over its area at the
  /// previous step against its target normal. The normal term cannot tell a face from its mirror
  /// image, so a face folded over where no map sees it stays folded; this term unfolds it, and
  /// resists the shrinking of faces where the targets disagree (docs/algorithms.md).
  double orientation_weight = 0.1;
  /// Displacements longer than this wavelength, as a fraction of the object's size (the bounding
  /// sphere's diameter), come from the coarse mesh (>= 0; 0 keeps the whole displacement). 0.33
  /// is 60 mean edge lengths on the armadillo.
  double anchor_wavelength_frac = 0.33;
  /// What the low band is taken of: `normal`, the displacement's component along the coarse
  /// mesh's vertex normals (a scalar field; tangential motion is left to the tangential term), or
  /// `vector`, the 3D displacement (before 2026-12-24).
  std::string anchor_field = "normal";
  /// `free`: three coordinates per vertex; `normal`: each vertex moves along its current normal
  /// only (a third of the unknowns and a much sparser factor, for very large meshes).
  std::string motion = "free";
  /// `direct`: the normal equations assembled from the cost functors' own Jacobians and factored
  /// by CHOLMOD, the symbolic analysis kept between steps on the same faces; `cholesky`: Ceres'
  /// sparse normal Cholesky (SuiteSparse) on the same residual blocks, a problem built per step;
  /// `cgnr`: Ceres' Jacobi-preconditioned conjugate gradients, no factor in memory.
  std::string linear_solver = "direct";
  int threads = 0;  ///< Threads of the solve (the direct solver's assembly, Ceres'); 0: all cores.

  Status Check() const;
  /// The position weight of step `step` (0-based).
  double PositionWeightAt(int step) const;
  /// The fields, once (core/options.h): the `[enhance]` table, its CLI flags, bounds and help.
  template <typename Self, typename Visit>
  static void Fields(Self& self, Visit&& visit) {
    visit("iterations", self.iterations,
          Opt().AtLeast(1).Flag("--iterations").Help("enhancement steps (each re-blends the maps, in merge)"));
    visit("position_weight_start", self.position_weight_start,
          Opt().Above(0).Flag("--position-weight-start").Help("first position weight (halves per step)"));
    visit("position_weight", self.position_weight,
          Opt().Above(0).Flag("--position-weight").Help("final position weight of the schedule"));
    visit("tangential_weight", self.tangential_weight,
          Opt().AtLeast(0).Flag("--tangential-weight").Help("weight keeping vertices from sliding"));
    visit(
        "orientation_weight", self.orientation_weight,
        Opt().AtLeast(0).Flag("--orientation-weight").Help("weight keeping faces oriented and their areas (0: none)"));
    visit("anchor_wavelength_frac", self.anchor_wavelength_frac,
          Opt()
              .In(0, 10)
              .Flag("--anchor-wavelength")
              .Help("displacements longer than this (of the object size) come from the coarse mesh (0: none)"));
    visit("anchor_field", self.anchor_field,
          Opt()
              .OneOf({"normal", "vector"})
              .Flag("--anchor-field")
              .Help("low band of the offset along the coarse normals (normal) or of the 3D displacement (vector)"));
    visit("motion", self.motion,
          Opt()
              .OneOf({"free", "normal"})
              .Flag("--motion")
              .Help("free (3 DoF per vertex) or normal (along the vertex normal)"));
    visit("linear_solver", self.linear_solver,
          Opt()
              .OneOf({"direct", "cholesky", "cgnr"})
              .Flag("--linear-solver")
              .Help("direct (assembled normal equations, analysis reused), cholesky or cgnr (Ceres)"));
    visit("threads", self.threads, Opt().In(0, 1024).Untracked().Help("solver threads (0: all cores)"));
  }
};

/// The per-face targets: one unit normal per face of the mesh, and optionally one confidence
/// (>= 0) per face (empty: 1 everywhere).
struct FaceTargets {
  std::vector<Eigen::Vector3d> normals;
  std::vector<double> weights;
};

/// One linearised step.
struct EnhancementStep {
  double position_weight = 0;
  /// The step's energy at its start and its end (evaluated, not the linear model's prediction).
  double initial_cost = 0, final_cost = 0;
  double seconds = 0;
  bool usable = false;  ///< Ceres says the solution is usable.
  Json ToJson() const;
};

struct EnhancementResult {
  Mesh mesh;  ///< The enhanced mesh (vertex normals recomputed, no face normals).
  std::vector<EnhancementStep> steps;
  double seconds = 0;
  bool usable = false;  ///< Every step usable.
  std::string report;   ///< The last step's Ceres brief report.
  Json ToJson() const;
};

/// The low-band projection of the header, for one mesh (the anchor: its connectivity, and for
/// `field = "normal"` its vertex normals). The factorisation of I + t L is made once and reused
/// for every step.
class DisplacementHighPass {
 public:
  /// `wavelength_frac` (of the mesh's bounding-sphere diameter) <= 0 makes Apply a no-op. `field`
  /// as EnhancementOptions::anchor_field. Returns once the filter's symbolic analysis is made
  /// (TakeAnalysis); its numeric factorisation runs on, on a thread of its own, and the first
  /// Apply waits for it (and returns its error, if it failed).
  static StatusOr<DisplacementHighPass> Create(const Mesh& mesh, double wavelength_frac,
                                               const std::string& field = "normal");
  DisplacementHighPass(DisplacementHighPass&&) noexcept;
  DisplacementHighPass& operator=(DisplacementHighPass&&) noexcept;
  ~DisplacementHighPass();
  /// Replaces the low band of `vertices` - `anchor` by zero (both of the mesh's vertex count).
  Status Apply(const std::vector<Eigen::Vector3d>& anchor, std::vector<Eigen::Vector3d>* vertices) const;
  /// The symbolic analysis of its factorisation (once: later calls give an empty solver), for
  /// EnhancementFactorCache::AdoptAnalysis. The `normal` motion's steps have its pattern.
  SparseCholesky TakeAnalysis();

 private:
  DisplacementHighPass();
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// What the `direct` solver's steps on one connectivity share: the sparsity of the normal
/// equations and CHOLMOD's symbolic analysis of it (ordering, supernodes). A step on other faces,
/// or in the other motion, makes them anew.
class EnhancementFactorCache {
 public:
  EnhancementFactorCache();
  EnhancementFactorCache(EnhancementFactorCache&&) noexcept;
  EnhancementFactorCache& operator=(EnhancementFactorCache&&) noexcept;
  ~EnhancementFactorCache();
  /// Starts from `analysis` (e.g. DisplacementHighPass::TakeAnalysis): the first step whose
  /// pattern is the analysis' makes no analysis of its own; one of another pattern makes one.
  void AdoptAnalysis(SparseCholesky analysis);
  /// How many symbolic analyses its steps made (0 while an adopted one serves).
  int analyses() const;
  struct Impl;
  Impl& impl() { return *impl_; }

 private:
  std::unique_ptr<Impl> impl_;
};

/// One step from `current` (its vertex normals give the tangent planes), anchored to `anchor`
/// (the coarse positions, one per vertex), toward `targets`, with position weight
/// `position_weight`; then `high_pass` (may be null). `cache` (may be null) keeps the direct
/// solver's analysis for the next step on the same faces. Errors name what does not match.
StatusOr<EnhancementStep> EnhanceStep(const Mesh& current, const std::vector<Eigen::Vector3d>& anchor,
                                      const FaceTargets& targets, double position_weight,
                                      const EnhancementOptions& options, const DisplacementHighPass* high_pass,
                                      EnhancementFactorCache* cache, Mesh* out);

/// `options.iterations` steps from `mesh` toward fixed `targets`, anchored to `mesh` itself.
StatusOr<EnhancementResult> EnhanceGeometry(const Mesh& mesh, const FaceTargets& targets,
                                            const EnhancementOptions& options);

/// Face targets from per-vertex normals (e.g. a file's vertex normals): the normalised mean of
/// each face's corners. They smooth the detail a second time; prefer the blend's face normals.
FaceTargets FaceTargetsFromVertexNormals(const Mesh& mesh, const std::vector<Eigen::Vector3d>& vertex_normals);

}  // namespace m23
