// Tangential snapping: each vertex slides within its tangent plane to where the flat normals of
// its one-ring best explain the map pixels that one-ring covers.
//
// The blend gives each face the mean of the map over its pixels, and the enhancement makes the
// faces meet those means; neither says where along the surface a vertex should sit. Where the
// maps show a crease (a sharp edge of the object, a groove), a face that straddles it gets the
// mean of both sides and the crease is smoothed. Snapping moves vertices onto such creases.
//
// For vertex i with one-ring R(i) (the faces around it), over the pixels p of every view that
// the render puts on R(i):
//   E_i(y) = sum_p w_p rho(1 - n_f(p; y)(y) . m_p) + proximity_weight P |y - x_i|^2 / l^2,
//   rho(d) = d / (d + s), s = 1 - cos(sigma),
// where y is the vertex's trial position, f(p; y) the face of the moved one-ring whose projection
// contains p (the outline of R(i) does not move, only its inner partition), n_f its unit normal,
// m_p the map's normal, w_p the blend's pixel weight, P the number of pixels and l the mean edge
// length. rho bounds what an outlier pixel can cost; the last term keeps a vertex where the maps
// do not care where it is (along a crease, on a flat region).
// A compass search in the tangent plane (steps from `step_edges` halving down to
// `min_step_edges` mean edge lengths) lowers E_i; a move that would turn a face by more than 60
// degrees or shrink it below a tenth of its area is refused. Vertices are visited colour by
// colour (no two neighbours in a colour), each colour in parallel.
#pragma once

#include "core/json.h"
#include "core/mesh.h"
#include "core/options.h"
#include "core/status.h"
#include "reconstruct/blending.h"

namespace m23 {

struct SnappingOptions {
  bool enabled = true;           ///< Snap between enhancement steps.
  double step_edges = 0.3;       ///< First compass step, mean edge lengths (> 0).
  double min_step_edges = 0.04;  ///< Last compass step (> 0, at most step_edges).
  double sigma_deg = 10.0;       ///< Scale of the robust pixel cost rho, degrees (> 0).
  int min_pixels = 6;            ///< A vertex whose one-ring covers fewer pixels stays (>= 1).
  /// Cost of moving, per pixel of the one-ring and squared mean edge length (>= 0): where the
  /// maps do not care (along a crease, on a flat region) a vertex stays where it is.
  double proximity_weight = 0.05;
  /// Pixels kept per face and view (>= 1): bounds memory when the maps are much denser than the mesh.
  int max_pixels_per_face = 16;
  /// Pixels this close to a depth discontinuity of the render (or its outline) are left out of
  /// the snapping (>= 0; 0: none), whatever the blend's own `occlusion_margin_px` (0): at an
  /// outline the map may show the face across a crease that the mesh puts there, and a vertex
  /// would follow it; the blend only averages such a pixel into a face's mean, where it fills
  /// faces seen near an outline alone (docs/algorithms.md, Blending, The occlusion margin).
  double occlusion_margin_px = 2.0;

  Status Check() const;
  /// The fields, once (core/options.h): the `[snap]` table, its CLI flags, bounds and help.
  template <typename Self, typename Visit>
  static void Fields(Self& self, Visit&& visit) {
    visit("enabled", self.enabled, Opt().Flag("!--no-snap").Help("snap vertices onto the maps' creases"));
    visit("step_edges", self.step_edges, Opt().Above(0).Help("first compass step, mean edge lengths"));
    visit("min_step_edges", self.min_step_edges, Opt().Above(0).Help("last compass step, mean edge lengths"));
    visit("sigma_deg", self.sigma_deg, Opt().Above(0).Below(90).Help("scale of the robust pixel cost, degrees"));
    visit("min_pixels", self.min_pixels, Opt().AtLeast(1).Help("a vertex whose one-ring covers fewer pixels stays"));
    visit("proximity_weight", self.proximity_weight, Opt().AtLeast(0).Help("pull toward the vertex's place"));
    visit("max_pixels_per_face", self.max_pixels_per_face, Opt().AtLeast(1).Help("pixels sampled per face"));
    visit("occlusion_margin_px", self.occlusion_margin_px,
          Opt().In(0, 1000).Help("pixels this close to a depth discontinuity are left out of the snapping (0: none)"));
  }
};

struct SnappingResult {
  int moved_vertices = 0;
  int considered_vertices = 0;                 ///< Vertices whose one-ring covers enough pixels.
  double energy_before = 0, energy_after = 0;  ///< Sum of E_i over the considered vertices.
  double seconds = 0;
  Json ToJson() const;
};

/// What snapping reads of a mesh's connectivity (each vertex's faces, and the colour classes of
/// vertices that share no face), kept between calls while the faces stay the same: the merge
/// pipeline snaps one connectivity at every step (about a second each at a million vertices).
struct SnappingTopology {
  std::vector<Eigen::Vector3i> faces;  ///< The faces it was made for.
  std::vector<std::vector<int>> vertex_faces;
  std::vector<std::vector<int>> classes;
};

/// Snaps `mesh` (in place; vertex normals recomputed) to the aligned views. The pixels' weights
/// and the visibility follow `blending` (min_cosine, border_px), the margin at depth steps `options`' own. `topology`
/// (may be null) is used when it was made for the mesh's faces, and made again otherwise.
StatusOr<SnappingResult> SnapToMaps(Mesh* mesh, const std::vector<AlignedView>& views, const BlendingOptions& blending,
                                    const SnappingOptions& options, SnappingTopology* topology = nullptr);

}  // namespace m23
