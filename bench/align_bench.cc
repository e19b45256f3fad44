#include "bench/align_bench.h"

#include <chrono>
#include <cstdlib>
#include <filesystem>

#include "core/logging.h"
#include "reconstruct/merge.h"
#include "reconstruct/synthetic.h"

namespace m23::bench {

Status AlignBenchOptions::Check() const {
  if (seeds < 1) return InvalidInput("seeds: must be at least 1");
  if (views < 1) return InvalidInput("views: must be at least 1");
  if (!(max_rot_deg > 0) || !(max_trans_frac > 0)) return InvalidInput("max_rot_deg, max_trans_frac: must be > 0");
  return Status::Ok();
}

StatusOr<Json> RunAlignBench(const AlignBenchOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  auto log = GetLogger("bench");
  SimulateOptions simulate;
  simulate.scene = ResolveSceneName(options.scene);
  simulate.views = options.views;
  simulate.width = options.width;
  simulate.height = options.height;
  simulate.init_rot_deg = options.init_rot_deg;
  simulate.init_trans_frac = options.init_trans_frac;
  AlignmentOptions alignment = options.alignment;
  alignment.initial_rot_deg = options.init_rot_deg;
  alignment.initial_trans_frac = options.init_trans_frac;

  Json seeds = Json::array();
  int converged_seeds = 0;
  for (int seed = 1; seed <= options.seeds; ++seed) {
    simulate.seed = static_cast<uint64_t>(seed);
    M23_ASSIGN_OR_RETURN(const SyntheticScene scene, Simulate(simulate));
    M23_ASSIGN_OR_RETURN(auto caster, RayCaster::Create(scene.coarse));
    const auto start = std::chrono::steady_clock::now();
    double worst_rot = 0, worst_trans = 0;
    for (const SyntheticView& view : scene.views) {
      M23_ASSIGN_OR_RETURN(const AlignmentResult result,
                           AlignView(*caster, view.normal_map, view.intrinsics, view.cam_from_world_init, alignment));
      const PoseError error = ComparePoses(result.cam_from_world, view.cam_from_world_true, scene.bounding_sphere);
      worst_rot = std::max(worst_rot, error.rotation_deg);
      worst_trans = std::max(worst_trans, error.translation_frac);
    }
    const bool converged = worst_rot < options.max_rot_deg && worst_trans < options.max_trans_frac;
    converged_seeds += converged;
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    log->info("seed {}: worst view {:.3f} deg, {:.5f} of the size{} ({:.0f} s)", seed, worst_rot, worst_trans,
              converged ? ", converged" : "", seconds);
    seeds.push_back({{"seed", seed},
                     {"worst_rotation_error_deg", worst_rot},
                     {"worst_translation_error_frac", worst_trans},
                     {"converged", converged},
                     {"seconds", seconds}});
  }
  return Json{
      {"benchmark", "align"},
      {"scene", options.scene},
      {"views", options.views},
      {"criterion", {{"max_rotation_deg", options.max_rot_deg}, {"max_translation_frac", options.max_trans_frac}}},
      {"seeds", seeds},
      {"converged_seeds", converged_seeds},
      {"total_seeds", options.seeds}};
}

}  // namespace m23::bench
