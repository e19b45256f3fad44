// Mapping normal maps onto a mesh and blending them into one normal per vertex
// (Merge2-3D, Berkiten et al., section 3.2).
//
// Each vertex is projected into each aligned view; it is seen when it is in front of the camera,
// inside the image, where the mesh rendered at that pose has the same depth (within
// `visibility_tolerance` mean edge lengths) and the map is valid. Each sample is rotated into the
// mesh frame and weighted by the cosine between the view ray and the vertex normal, the distance
// to the mask border (ramping to 1 at `border_px` pixels) and the map's confidence.
//
// The blend minimises over the per-vertex normals N (docs/algorithms.md):
//   sum_i sum_v w_iv |N_i - n_iv|^2
//   + edge_weight sum_(i,j) sum_v min(w_iv, w_jv) |(N_i - N_j) - (n_iv - n_jv)|^2
//   + unseen_weight sum_(i unseen) |N_i - m_i|^2 + unseen_weight sum_(i,j unseen by all) |(N_i - N_j) - (m_i - m_j)|^2
//   + regularization sum_i |N_i - m_i|^2,
// where m is the mesh's own normal: a vertex term pulling each normal to the weighted consensus of
// its samples, and an edge term keeping the differences between neighbours that each single map
// saw (gradient domain, as in Poisson image editing), so that a map biased against another leaves
// no seam. One sparse Cholesky factorisation (CHOLMOD) serves the three coordinates; the result
// is renormalised.
#pragma once

#include <opencv2/core.hpp>
#include <vector>

#include "core/camera.h"
#include "core/geometry.h"
#include "core/image_io.h"
#include "core/json.h"
#include "core/mesh.h"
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
  double edge_weight = 3.0;           ///< Weight of the gradient (edge) term (>= 0).
  double unseen_weight = 0.01;        ///< Weight of the mesh's own normal where no map sees (> 0).
  double regularization = 1e-6;       ///< Pull of every normal to the mesh's (> 0; keeps it definite).
  double visibility_tolerance = 1.5;  ///< Depth test tolerance, mean edge lengths (> 0).
  double border_px = 5.0;             ///< Distance to the mask border where weights reach 1 (>= 0).
  double min_cosine = 0.1;            ///< Samples seen more obliquely are dropped (in [0, 1)).

  Status Check() const;
};

/// Per-vertex samples of one view.
struct VertexSample {
  int view = 0;
  Eigen::Vector3d normal;  ///< In the mesh (world) frame.
  double weight = 0;
};

struct BlendResult {
  std::vector<Eigen::Vector3d> normals;  ///< One unit normal per vertex.
  std::vector<int> views_per_vertex;     ///< How many maps saw each vertex.
  int seen_vertices = 0;
  double seconds = 0;
  Json ToJson() const;
};

/// The samples of every vertex in every view (visibility by the rendered depth).
StatusOr<std::vector<std::vector<VertexSample>>> MapNormalsToVertices(const RayCaster& caster,
                                                                      const std::vector<AlignedView>& views,
                                                                      const BlendingOptions& options);

/// Blends the views' normals on the caster's mesh.
StatusOr<BlendResult> BlendNormals(const RayCaster& caster, const std::vector<AlignedView>& views,
                                   const BlendingOptions& options);

}  // namespace m23
