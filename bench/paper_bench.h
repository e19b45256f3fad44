// The Merge2-3D paper's comparison (its Figures 3 to 5): our geometry step against iterated
// screened Poisson and iterated Nehab et al. 2005 on identical inputs, evaluated against the
// truth. Behind `merge23d bench paper`.
#pragma once

#include <cstdint>
#include <string>

#include "core/json.h"
#include "core/status.h"
#include "reconstruct/baselines/nehab.h"
#include "reconstruct/baselines/poisson.h"
#include "reconstruct/evaluation.h"
#include "reconstruct/merge.h"

namespace m23 {

struct PaperBenchOptions {
  /// `armadillo` (meshes/armadillo.obj under M23_SHARED_DATA_DIR, else ../shared/data), `cube`,
  /// `bumpy`, `sphere`, or the path of a .ply/.obj mesh.
  std::string scene = "armadillo";
  /// Simulated views (>= 1); unused for `cube` and with `exact_normals`.
  int views = 6;
  /// Seed of the simulation (noise, initial poses).
  uint64_t seed = 1;
  /// Normal-map size, pixels (> 0).
  int width = 1024;
  int height = 768;
  /// Map noise, degrees per tangent axis (>= 0).
  double noise_deg = 1.0;
  /// Initial pose error of each view: rotation, degrees, and translation, fraction of the object
  /// size (>= 0); alignment starts there.
  double init_rot_deg = 5.0;
  double init_trans_frac = 0.05;
  /// A rig's views (SimulateOptions::tied): one initial object-pose error for all views, aligned
  /// jointly (ours.alignment.tied is set).
  bool tied = false;
  /// Procedural scene subdivision level (cube cells = 2^level), as SimulateOptions::level.
  int level = 6;
  /// Normals drawn into the maps (SimulateOptions::map_normals): `face` (the truth's flat faces,
  /// the normals of the surface the evaluation measures) or `smooth` (interpolated vertex
  /// normals, the normals of no surface: see docs/baselines.md).
  std::string map_normals = "face";
  /// Calibration mode: no maps, no alignment. Ours gets the truth's exact face normals as fixed
  /// targets (the coarse mesh shares the truth's faces, so the truth is reachable; `exact_ours`
  /// settings), and again targets made from the truth's exact vertex normals
  /// (`ours_vertex_targets`, the pipeline's enhancement settings); the baselines get the exact
  /// vertex normals. The cube always runs this way on the truth itself (the paper's
  /// Figure 4).
  bool exact_normals = false;
  /// Ours in calibration mode: fixed targets tied to the faces, so no tangential term, no
  /// orientation term (no fold to undo, and it would slow the faces' change of area), no low band
  /// from the coarse mesh, and a position weight falling to 1e-5 over 12 steps.
  EnhancementOptions exact_ours = [] {
    EnhancementOptions o;
    o.iterations = 12;
    o.position_weight = 1e-5;
    o.tangential_weight = 0;
    o.orientation_weight = 0;
    o.anchor_wavelength_frac = 0;
    return o;
  }();
  /// Scale mode (0: off): after simulation the truth and the coarse mesh are subdivided alike
  /// (edge midpoints: every edge while that stays under the count, then the truth's longest
  /// edges) to at least this many vertices, so the same surfaces carry more vertices. The maps
  /// are rendered before, from the same surface. Not with the cube or `exact_normals`.
  int subdivide_to_vertices = 0;
  /// Methods to run, in this order; each one of `ours`, `ours_true_poses` (ours from the true
  /// poses, not aligned: needs maps), `poisson`, `nehab`.
  std::vector<std::string> methods = {"ours", "poisson", "nehab"};
  /// When not empty: writes index.html, heatmaps and shaded renders there.
  std::string report_dir;

  /// Ours: the whole pipeline (alignment, blending, enhancement, passes) as `merge` runs it.
  MergeOptions ours;
  PoissonOptions poisson;
  NehabOptions nehab;
  EvaluationOptions evaluation;

  Status Check() const;
};

/// Runs the comparison. Ours runs RunMergePipeline; the baselines get the vertex normals of the
/// pipeline's first blend (on the coarse mesh at the first pass's aligned poses), the same maps
/// and confidence. The JSON holds `scene`, `input` (how the targets were made, alignment
/// and blend statistics), `coarse` (the input mesh's errors), `methods` (per method `name`,
/// `rms_over_radius`, `mean_over_radius`, `p95_over_radius`, `normal_mean_deg`, `seconds`,
/// `peak_rss_mb`, `details`, and for the cube `edge_dihedral_error_deg`) and `ratios`
/// (`ours_over_poisson_rms`, `ours_over_nehab_rms`, when those methods ran). `ours_true_poses`
/// runs the same pipeline from the views' true poses without aligning them; with `ours` the
/// ratios then hold what the alignment costs: `ours_over_coarse_rms`,
/// `ours_true_poses_over_coarse_rms`, their difference `alignment_cost_of_coarse_rms`, and
/// `alignment_cost_normal_mean_deg`.
StatusOr<Json> RunPaperBench(const PaperBenchOptions& options);

/// Mean error, degrees, of the dihedral angle along the truth's sharp edges (faces meeting at
/// more than 30 degrees; edges at a corner, a vertex with more than two sharp edges, left out):
/// at each edge's midpoint the angle between the normals of `mesh`'s faces closest to the
/// points `offset` into each of the two truth faces, against the truth's own angle.
StatusOr<double> EdgeDihedralErrorDeg(const Mesh& mesh, const Mesh& truth, double offset);

/// Splits edges of `truth` and `coarse` (which share their faces) alike until they have at least
/// `min_vertices` vertices: all edges while the count stays at most `min_vertices`, then the
/// truth's longest. New vertices sit at edge midpoints, so both keep their shapes.
Status SubdivideAlike(int min_vertices, Mesh* truth, Mesh* coarse);

/// Peak resident memory of the process since the last ResetPeakRss(), MB (Linux VmHWM).
double PeakRssMb();
/// Resets the peak (writes 5 to /proc/self/clear_refs); false where the kernel refuses.
bool ResetPeakRss();

}  // namespace m23
