// Benchmark of the alignment over many seeds: issue 7's criterion (rotation under 0.1 degree and
// translation under 0.001 of the object size from 5 degrees and 0.05) counted per seed.
#pragma once

#include <string>

#include "core/json.h"
#include "core/status.h"
#include "reconstruct/alignment.h"

namespace m23::bench {

struct AlignBenchOptions {
  std::string scene = "armadillo";  ///< armadillo (shared data), cube, sphere, bumpy or a mesh path.
  int seeds = 20;                   ///< Seeds 1..seeds (>= 1).
  int views = 6;                    ///< Views per seed (>= 1).
  int width = 1024, height = 768;   ///< Map size.
  double init_rot_deg = 5.0;        ///< Initial rotation error, degrees.
  double init_trans_frac = 0.05;    ///< Initial translation error, fraction of the size.
  double max_rot_deg = 0.1;         ///< A view converged below both thresholds.
  double max_trans_frac = 0.001;
  /// Start every view at its true pose (the simplex still sized by init_*): where the optimiser
  /// settles then is the floor the energy itself sets, whatever the start.
  bool from_truth = false;
  /// Views tied by a rig: the simulation draws one object-pose error for all views and the
  /// alignment is joint (AlignmentOptions::tied).
  bool tied = false;
  /// Also align every seed with the reference settings (every pixel rendered,
  /// bounded_render = false, fine_pixel_step = 1) and print the speed ratio and its errors.
  bool reference = false;
  /// Passes of the merge pipeline (merge23d merge's --passes): the errors are the last pass's.
  int passes = 1;
  AlignmentOptions alignment;  ///< initial_* are set from the fields above.

  Status Check() const;
};

/// Per seed: the worst view's errors, whether every view converged, seconds; and in total the
/// number of converged seeds.
StatusOr<Json> RunAlignBench(const AlignBenchOptions& options);

}  // namespace m23::bench
