// Adaptive subdivision for the blend: where the maps are denser than the mesh, an edge whose
// projection into a view that sees both its ends is longer than `max_edge_px` is split at its
// midpoint, so the maps' detail has vertices to live on (issue 7, "Resolution").
#pragma once

#include <vector>

#include "core/config.h"
#include "core/json.h"
#include "core/mesh.h"
#include "core/options.h"
#include "core/raycaster.h"
#include "core/status.h"
#include "reconstruct/blending.h"

namespace m23 {

struct SubdivisionOptions {
  /// Longest projected edge kept, pixels (> 0); 0 turns subdivision off.
  double max_edge_px = 0.0;
  /// Rounds of splitting (each halves the long edges), at most (>= 1).
  int max_rounds = 3;

  Status Check() const;
  /// The fields, once (in `[blend]`, as max_edge_px and max_subdivision_rounds).
  template <typename Self, typename Visit>
  static void Fields(Self& self, Visit&& visit) {
    visit("max_edge_px", self.max_edge_px,
          Opt()
              .AtLeast(0)
              .Flag("--subdivide-px")
              .Help("split edges longer than this in a view before blending (0: off)"));
    visit("max_subdivision_rounds", self.max_rounds, Opt().In(1, 8).Help("rounds of edge splitting"));
  }
};

struct SubdivisionResult {
  Mesh mesh;            ///< With vertex normals (the split edges' normalised mean).
  int rounds = 0;       ///< Rounds that split something.
  int split_edges = 0;  ///< Over all rounds; one vertex added per split edge.
  Json ToJson() const;
};

/// Splits long edges (red-green: a face with one, two or three split edges becomes two, three or
/// four faces, so the mesh stays conforming). Which vertices a view sees is decided as in the
/// blend (`MapNormalsToVertices` with `blending`). The new vertices sit at the edge midpoints;
/// the enhancement moves them.
StatusOr<SubdivisionResult> SubdivideForViews(const Mesh& mesh, const std::vector<AlignedView>& views,
                                              const BlendingOptions& blending, const SubdivisionOptions& options);

/// One red-green split of the edges marked in `split` (one flag per UniqueEdges(mesh) entry).
Mesh SplitEdges(const Mesh& mesh, const std::vector<std::pair<int, int>>& edges, const std::vector<bool>& split);

}  // namespace m23
