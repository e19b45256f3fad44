// Benchmark of the alignment over many seeds: how many seeds have every view within 0.1 degree and
// 0.001 of the object's size of its true pose, from 5 degrees and 0.05 of the size.
#pragma once

#include <string>

#include "core/json.h"
#include "core/options.h"
#include "core/status.h"
#include "reconstruct/alignment.h"
#include "reconstruct/merge.h"

namespace m23::bench {

/// `merge23d bench align`. The alignment's own table (AlignmentOptions) gives its flags; of them,
/// --init-rot-deg and --init-trans-frac are also the error the simulation draws, and --tied also
/// makes it draw one object-pose error for all views.
struct AlignBenchOptions {
  std::string scene = "armadillo";  ///< armadillo (shared data), cube, sphere, bumpy or a mesh path.
  int seeds = 20;                   ///< Seeds 1..seeds (>= 1).
  int views = 6;                    ///< Views per seed (>= 1).
  int width = 1024;                 ///< Map width, pixels.
  int height = 768;                 ///< Map height, pixels.
  double max_rot_deg = 0.1;         ///< A view converged below both thresholds.
  double max_trans_frac = 0.001;
  /// Start every view at its true pose (the simplex still sized by the alignment's initial_*):
  /// where the optimiser settles then is the floor the energy itself sets, whatever the start.
  bool from_truth = false;
  /// Also align every seed with the reference settings (every pixel rendered,
  /// bounded_render = false, fine_pixel_step = 1) and print the speed ratio and its errors.
  bool reference = false;
  /// Passes of the merge pipeline (merge23d merge's --passes): the errors are the last pass's.
  int passes = 1;
  /// What the later passes align each view against (MergeOptions::refine_targets).
  std::string refine_targets = MergeOptions().refine_targets;
  AlignmentOptions alignment;  ///< Its own table and flags.

  Status Check() const;
  template <typename Self, typename Visit>
  static void Fields(Self& self, Visit&& visit) {
    visit("scene", self.scene,
          Opt().Flag("--scene").Help("armadillo (shared data), cube, sphere, bumpy or a mesh path"));
    visit("seeds", self.seeds, Opt().AtLeast(1).Flag("--seeds").Help("seeds 1..N"));
    visit("views", self.views, Opt().In(1, 360).Flag("--views").Help("views per seed"));
    visit("width", self.width, Opt().In(16, 16384).Flag("--width").Help("map width, pixels"));
    visit("height", self.height, Opt().In(16, 16384).Flag("--height").Help("map height, pixels"));
    visit("max_rot_deg", self.max_rot_deg, Opt().Above(0).Help("a view converged below this rotation error, degrees"));
    visit("max_trans_frac", self.max_trans_frac,
          Opt().Above(0).Help("... and this translation error, of the object's size"));
    visit(
        "from_truth", self.from_truth,
        Opt().Flag("--from-truth").Help("start at the true poses: the floor the energy sets, whatever the optimiser"));
    visit("reference", self.reference,
          Opt()
              .Flag("--reference")
              .Help("also align each seed as issue 15 found it (full render of every pixel, one ray at a time): speed "
                    "ratio, its errors"));
    visit("passes", self.passes, Opt().In(1, 100).Flag("--passes").Help("merge pipeline passes; errors of the last"));
    visit("refine_targets", self.refine_targets,
          Opt()
              .OneOf({"mesh", "other_views"})
              .Flag("--refine-targets")
              .Help("what the later passes align each view against (merge's [merge] refine_targets)"));
    visit("alignment", self.alignment, Opt().Runtime());  // its own table, its own flags
  }
};

/// Per seed: the worst view's errors, whether every view converged, seconds; and in total the
/// number of converged seeds.
StatusOr<Json> RunAlignBench(const AlignBenchOptions& options);

}  // namespace m23::bench
