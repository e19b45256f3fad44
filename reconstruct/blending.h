// Mapping normal maps onto a mesh and blending them into one normal per face (Merge2-3D,
// Berkiten et al., section 3.2, with faces in place of vertices).
//
// Each aligned view renders the mesh; every pixel where the map is valid and a face is hit gives
// that face a sample of the map, rotated into the mesh frame and weighted by the cosine between
// the view ray and the face, the distance to the mask border (ramping to 1 at `border_px`) and
// the map's confidence. Pixels within `occlusion_margin_px` of a depth discontinuity of the
// render (or of its silhouette) can be left out, where the map may show another part of the object
// than the mesh does; off by default, because the strips it drops are where the faces seen only
// near an outline get their samples (the snapping keeps its own margin: docs/algorithms.md,
// Blending, The occlusion margin). A face's sample in a view is the weighted mean of its pixels: the mean
// normal over a surface patch is its vector area, the normal of the flat face through the patch's
// corners, so this is the target a flat face can meet exactly (bilinear samples at the vertices
// would average three such normals again).
//
// The blend minimises over the per-face normals N (docs/algorithms.md):
//   sum_f sum_v w_fv |N_f - n_fv|^2
//   + edge_weight sum_(f,g adjacent) sum_v min(w_fv, w_gv) |(N_f - N_g) - (n_fv - n_gv)|^2
//   + unseen_weight sum_(f unseen) |N_f - m_f|^2 + unseen_weight sum_(f,g seen by no common view) |(N_f - N_g) - (m_f -
//   m_g)|^2
//   + regularization sum_f |N_f - m_f|^2,
// where m is the mesh's own face normal: a data term pulling each normal to the weighted
// consensus of its samples, and a gradient term keeping the differences between neighbours that
// each single map saw (gradient domain, as in Poisson image editing), so that a map biased
// against another leaves no seam. One sparse Cholesky factorisation (CHOLMOD) serves the three
// coordinates; the result is renormalised. Per-vertex normals are the angle-weighted mean of the
// blended face normals (ComputeVertexNormals' definition).
#pragma once

#include <Eigen/SparseCore>
#include <array>
#include <opencv2/core.hpp>
#include <utility>
#include <vector>

#include "core/camera.h"
#include "core/config.h"
#include "core/geometry.h"
#include "core/image_io.h"
#include "core/json.h"
#include "core/mesh.h"
#include "core/options.h"
#include "core/raycaster.h"
#include "core/status.h"

namespace m23 {

/// One view, aligned.
struct AlignedView {
  NormalMap map;
  CameraIntrinsics intrinsics;
  Rigid3d cam_from_world;
  cv::Mat confidence;  ///< Optional CV_32F in [0, 1] per pixel (empty: all 1).
};

struct BlendingOptions {
  double edge_weight = 3.0;      ///< Weight of the gradient (edge) term (>= 0).
  double unseen_weight = 0.01;   ///< Weight of the mesh's own normal where no map sees (> 0).
  double regularization = 1e-6;  ///< Pull of every normal to the mesh's (> 0; keeps it definite).
  /// Depth tolerance, mean edge lengths (> 0): a vertex sample's depth test, and the depth step
  /// between neighbouring pixels of a render that counts as a discontinuity.
  double visibility_tolerance = 1.5;
  double border_px = 5.0;   ///< Distance to the mask border where weights reach 1 (>= 0).
  double min_cosine = 0.3;  ///< Samples seen more obliquely are dropped (in [0, 1)).
  /// Pixels this close to a depth discontinuity of the render are dropped (>= 0; 0: none, the
  /// default since 2026-12-25: 2 px measured worse on every scene and on the demo session; the
  /// snapping has its own, SnappingOptions::occlusion_margin_px).
  double occlusion_margin_px = 0.0;
  /// A face's sample in a view reaches full weight with this many pixels (>= 1); fewer pixels
  /// (a face cut by a silhouette or seen edge-on) weigh proportionally less.
  double full_weight_pixels = 3.0;

  Status Check() const;
  /// The fields, once (core/options.h): the `[blend]` table, its CLI flags, bounds and help.
  template <typename Self, typename Visit>
  static void Fields(Self& self, Visit&& visit) {
    visit("edge_weight", self.edge_weight, Opt().AtLeast(0).Flag("--edge-weight").Help("gradient (edge) term weight"));
    visit("unseen_weight", self.unseen_weight, Opt().Above(0).Help("weight of the mesh's normal where no map sees"));
    visit("regularization", self.regularization, Opt().Above(0).Help("pull of every normal to the mesh's"));
    visit("visibility_tolerance", self.visibility_tolerance,
          Opt().Above(0).Help("depth tolerance of the visibility test, mean edge lengths"));
    visit("border_px", self.border_px, Opt().AtLeast(0).Help("distance to the mask border where weights reach 1"));
    visit("min_cosine", self.min_cosine, Opt().AtLeast(0).Below(1).Help("samples seen more obliquely are dropped"));
    visit("occlusion_margin_px", self.occlusion_margin_px,
          Opt().In(0, 1000).Help("pixels this close to a depth discontinuity are dropped (0: none)"));
    visit("full_weight_pixels", self.full_weight_pixels,
          Opt().AtLeast(1).Help("pixels a face needs in a view for that view's full weight"));
  }
};

/// Per-vertex samples of one view (used to decide where to subdivide).
struct VertexSample {
  int view = 0;
  Eigen::Vector3d normal;  ///< In the mesh (world) frame.
  double weight = 0;
};

/// One view's sample of one face: the weighted mean of the map over the pixels the face covers.
struct FaceSample {
  int view = 0;
  Eigen::Vector3d normal;  ///< Unit, in the mesh (world) frame.
  double weight = 0;       ///< Mean pixel weight times min(1, pixels / full_weight_pixels).
  int pixels = 0;
};

/// Every face's samples, in compressed rows: face f's are samples[offsets[f]] to
/// samples[offsets[f + 1] - 1], in view order.
struct FaceSampleTable {
  std::vector<size_t> offsets;  ///< faces + 1 entries.
  std::vector<FaceSample> samples;
  size_t Begin(size_t face) const { return offsets[face]; }
  size_t End(size_t face) const { return offsets[face + 1]; }
};

struct BlendResult {
  std::vector<Eigen::Vector3d> face_normals;  ///< One unit normal per face: the enhancement's targets.
  std::vector<int> views_per_face;            ///< How many maps saw each face.
  std::vector<Eigen::Vector3d> normals;       ///< One unit normal per vertex, from the face normals.
  std::vector<int> views_per_vertex;          ///< How many maps saw some face of each vertex.
  int seen_faces = 0;
  int seen_vertices = 0;
  /// Conjugate-gradient iterations of the solve (the most any of the three columns took); -1 where
  /// they did not converge and the system was factorised instead.
  int solver_iterations = 0;
  double seconds = 0;
  Json ToJson() const;
};

/// The samples of every vertex in every view (visibility by the rendered depth).
StatusOr<std::vector<std::vector<VertexSample>>> MapNormalsToVertices(const RayCaster& caster,
                                                                      const std::vector<AlignedView>& views,
                                                                      const BlendingOptions& options);

/// The map pixels that the render of a mesh puts on each of its faces, in one view, by the
/// blend's rules (valid in the mask, not within occlusion_margin_px of a discontinuity, positive
/// weight), in compressed rows: face f's are entries offsets[f] to offsets[f + 1] - 1.
struct FacePixels {
  std::vector<size_t> offsets;          ///< faces + 1 entries.
  std::vector<Eigen::Vector2f> pixel;   ///< Image coordinates (pixel centres are integers).
  std::vector<Eigen::Vector3f> normal;  ///< The map's normal, mesh (world) frame.
  std::vector<float> weight;            ///< Border ramp times confidence, in (0, 1].
  /// Cosine between the view ray to each face's centroid and its normal (< 0: facing away), for
  /// the faces with pixels; NaN for the others (so that no `>=` test passes).
  std::vector<float> face_cosine;
};

/// The pixels of `view` on each face of the caster's mesh. `max_per_face` > 0 keeps at most that
/// many per face (evenly spread over the face's pixels).
StatusOr<FacePixels> CollectFacePixels(const RayCaster& caster, const AlignedView& view, const BlendingOptions& options,
                                       int max_per_face = 0);

/// The samples of every face in every view (visibility by the render's face ids).
StatusOr<FaceSampleTable> MapNormalsToFaces(const RayCaster& caster, const std::vector<AlignedView>& views,
                                            const BlendingOptions& options);

/// Per view, each face's normal as the *other* views' maps show it (world frame): the weighted
/// mean of their samples (MapNormalsToFaces, the blend's data weights), and the face's own normal
/// where no other view sees it. What a view is aligned against in the merge's later passes
/// (`[merge] refine_targets`): the enhanced mesh carries the detail of every map, each at its own
/// pose, so a view aligned on the mesh's own faces finds its own detail where it put it.
StatusOr<std::vector<std::vector<Eigen::Vector3f>>> OtherViewsFaceNormals(const RayCaster& caster,
                                                                          const std::vector<AlignedView>& views,
                                                                          const BlendingOptions& options);

/// What the blends on one connectivity share (a merge's steps blend on the same faces): the
/// adjacent face pairs and the sparsity of the blend's system, with where each face's and each
/// pair's terms go in its values.
struct BlendingTopology {
  std::vector<Eigen::Vector3i> faces;                     ///< The faces it was made for.
  std::vector<std::pair<int, int>> pairs;                 ///< AdjacentFacePairs, in its order.
  Eigen::SparseMatrix<double> pattern;                    ///< The system's sparsity (both triangles).
  std::vector<Eigen::Index> diagonal;                     ///< Per face: its diagonal entry in the values.
  std::vector<std::array<Eigen::Index, 2>> pair_entries;  ///< Per pair (f, g): (f, g) and (g, f).
};

/// Blends the views' normals on the caster's mesh. Errors name the view that does not match.
/// The system is solved by conjugate gradients to a relative residual of 1e-8, or, should they
/// not converge, by a sparse Cholesky factorisation. `fold_prior` (optional, one normal per face;
/// the merge pipeline passes the coarse mesh's): a face whose own normal has turned more than 90
/// degrees from it is folded over, and where no view sees it, it falls back on the prior's normal
/// instead of its own (which would keep the fold). `initial` (optional, one vector per face) is
/// where the conjugate gradients begin, the mesh's own normals otherwise: the merge pipeline
/// passes the last step's blend, which the small step between two blends leaves nearly solved.
/// `topology` (may be null) is used when it was made for the mesh's faces, and made again
/// otherwise; the result is the same either way.
StatusOr<BlendResult> BlendNormals(const RayCaster& caster, const std::vector<AlignedView>& views,
                                   const BlendingOptions& options,
                                   const std::vector<Eigen::Vector3d>* fold_prior = nullptr,
                                   const std::vector<Eigen::Vector3d>* initial = nullptr,
                                   BlendingTopology* topology = nullptr);

/// The views' masks and confidences checked against their maps and cameras.
Status CheckAlignedViews(const std::vector<AlignedView>& views);

}  // namespace m23
